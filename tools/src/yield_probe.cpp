// `dragsim yield`: the probes of each density's bisection are ordinary runs branched from its
// flowing source, started, resumed or extended by child processes (a process pool), and
// classified from their tracer samples alone.
#include "tools/src/yield_probe.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/run_directory.hpp"
#include "checkpoint/scenario.hpp"
#include "tools/src/drag_fit.hpp"
#include "tools/src/process_pool.hpp"
#include "tools/src/sweep.hpp"
#include "tools/src/tracer_log.hpp"

namespace dragsim {
namespace fs = std::filesystem;

ProbeVerdict classify_probe(const std::string& run_dir, long window_steps, double stuck_speed, double decel) {
  const std::vector<TracerRow> rows = read_tracer_log(RunDirectory(run_dir).tracer_csv());
  if (rows.empty()) throw InputError(run_dir + "/tracer.csv has no samples");
  const long last = rows.back().step;
  ProbeVerdict v;
  double sum = 0.0, previous = 0.0;
  long previous_samples = 0;
  for (const TracerRow& r : rows) {
    const double speed = -(r.vx - r.grains_vx);  // through the bed, not with it
    if (r.step > last - window_steps)
      sum += speed, ++v.samples;
    else if (r.step > last - 2 * window_steps)
      previous += speed, ++previous_samples;
  }
  v.window_speed = sum / v.samples;
  v.previous_speed = previous_samples > 0 ? previous / previous_samples : v.window_speed;
  v.stuck = v.window_speed < stuck_speed;
  v.decelerating = !v.stuck && v.window_speed < (1.0 - decel) * v.previous_speed;
  return v;
}

namespace {

// One finished force-driven run of a source.
struct SourceRun {
  std::string dir;
  double phi = 0.0, force = 0.0, speed = 0.0, speed_error = 0.0, dt = 0.0;
  std::int64_t seed = 0;
  bool fit_point = false;  // flowing with a steady speed: a point of the extrapolation
};

std::string number(double v) {
  std::ostringstream s;
  s.precision(9);
  s << v;
  return s.str();
}

// A run that reached its last step (a run stopped by a signal has a summary at the step it reached).
bool finished(const fs::path& dir) {
  const RunDirectory run(dir);
  if (!fs::exists(run.summary()) || !fs::exists(run.record())) return false;
  std::ifstream in(run.summary());
  const nlohmann::json s = nlohmann::json::parse(in, nullptr, false);
  return s.is_object() && s.contains("steps") && s["steps"].is_number() &&
         s["steps"].get<long>() >= run.read_record().target_step;
}

// The run directories a source names: a manifest's output folder, a folder of runs, or a run.
std::vector<std::string> runs_of(const std::string& source) {
  fs::path folder = source;
  if (fs::is_regular_file(source)) folder = sweep_output_dir(source);
  if (!fs::is_directory(folder)) throw InputError("yield: " + folder.string() + " is not a folder of runs");
  if (fs::exists(RunDirectory(folder).record())) return {folder.string()};
  std::vector<std::string> dirs;
  for (const auto& entry : fs::directory_iterator(folder))
    if (entry.is_directory() && finished(entry.path())) dirs.push_back(entry.path().string());
  std::sort(dirs.begin(), dirs.end());
  return dirs;
}

SourceRun read_source(const std::string& dir) {
  const RunDirectory run(dir);
  SourceRun r;
  r.dir = dir;
  const Scenario s = Scenario::from_file(run.scenario().string());
  if (s.text("tracer.drive") != "force")
    throw InputError("yield: " + dir + " is velocity-driven; the yield force needs force-driven runs");
  r.force = s.real("tracer.force");
  r.seed = s.integer("run.seed");
  r.dt = s.real("run.dt");
  std::ifstream in(run.summary());
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    r.phi = j.at("phi").get<double>();
    const auto& t = j.at("tracer");
    r.fit_point = t.at("V_mean").is_number() && t.at("V_stderr").is_number() && t.value("motion", "flowing") == "flowing";
    if (r.fit_point) r.speed = t.at("V_mean").get<double>(), r.speed_error = t.at("V_stderr").get<double>();
  } catch (const std::exception& e) {
    throw InputError(run.summary().string() + ": " + e.what());
  }
  return r;
}

// One density's bisection and its probes.
struct Density {
  double phi = 0.0;
  SourceRun source;
  std::string checkpoint;
  long checkpoint_step = 0;
  Bracket bracket;
  std::string probe;  // the probe still deciding (decelerating), run on next round; empty: none
  double probe_force = 0.0;
  nlohmann::ordered_json probes = nlohmann::ordered_json::array();
  std::vector<DragPoint> points;  // for the extrapolation
};

// A finished probe's verdict, and whether it runs on (still decelerating, extensions left).
struct ProbeState {
  ProbeVerdict verdict;
  RunRecord record;
  bool runs_on = false;
  double tau(double dt) const { return (record.target_step - record.branched_at_step) * dt; }
};
ProbeState probe_state(const std::string& dir, const YieldOptions& o, double dt) {
  ProbeState p;
  p.verdict = classify_probe(dir, std::lround(o.window_tau / dt), o.stuck_speed, o.decel);
  p.record = RunDirectory(dir).read_record();
  const long extensions = (p.record.target_step - p.record.branched_at_step) / std::lround(o.probe_tau / dt) - 1;
  p.runs_on = p.verdict.decelerating && extensions < o.max_extensions;
  return p;
}

}  // namespace

int yield_command(const YieldOptions& o) {
  if (o.sources.empty()) throw InputError("yield: give a sweep manifest or a folder of runs");
  if (!(o.tolerance > 0.0)) throw InputError("yield: --tolerance must be > 0");
  if (!(o.window_tau > 0.0) || !(o.probe_tau > o.window_tau))
    throw InputError("yield: need --probe-tau > --window-tau > 0 (the window is the end of each probe)");
  if (!(o.stuck_speed > 0.0)) throw InputError("yield: --stuck-speed must be > 0");
  std::map<long, Density> densities;  // by phi in 1e-4 steps, as `dragsim fit` groups them
  for (const std::string& source : o.sources)
    for (const std::string& dir : runs_of(source)) {
      const SourceRun r = read_source(dir);
      Density& d = densities[std::lround(r.phi * 1e4)];
      d.phi = r.phi;
      if (r.fit_point) d.points.push_back({r.phi, r.force, r.speed, r.speed_error});
      // The branch point: the lowest force that still flows at the lowest seed.
      const bool flowing = !classify_probe(dir, std::lround(o.window_tau / r.dt), o.stuck_speed, o.decel).stuck;
      const bool better = d.source.dir.empty() || r.seed < d.source.seed ||
                          (r.seed == d.source.seed && r.force < d.source.force);
      if (flowing && better) d.source = r;
    }
  if (densities.empty()) throw InputError("yield: no finished run in " + o.sources.front());
  const fs::path first = fs::is_regular_file(o.sources.front()) ? fs::path(sweep_output_dir(o.sources.front()))
                                                                 : fs::path(o.sources.front());
  const fs::path out = o.out.empty() ? first / "yield_probes" : fs::path(o.out);
  fs::create_directories(out);

  for (auto& [key, d] : densities) {
    if (d.source.dir.empty()) continue;
    const auto checkpoints = RunDirectory(d.source.dir).list_checkpoints();
    if (checkpoints.empty()) throw InputError("yield: " + d.source.dir + " has no checkpoint to branch from");
    d.checkpoint = checkpoints.back().second.string();
    d.checkpoint_step = checkpoints.back().first;
    d.bracket = {0.0, d.source.force};
  }
  // Lock step: each round probes the midpoint of every bracket still too wide, in parallel.
  for (int round = 1;; ++round) {
    std::vector<Density*> open;
    for (auto& [key, d] : densities)
      if (!d.source.dir.empty() && d.bracket.width() > o.tolerance) open.push_back(&d);
    if (open.empty()) break;
    std::vector<std::vector<std::string>> jobs;
    std::vector<std::string> names, dirs;
    std::vector<double> forces;
    const std::string self = fs::read_symlink("/proc/self/exe").string();
    for (Density* d : open) {
      const long probe_steps = std::lround(o.probe_tau / d->source.dt);
      if (d->probe.empty()) {  // a new probe at the midpoint
        d->probe_force = d->bracket.midpoint();
        d->probe = (out / ("phi" + number(d->phi) + "_F" + number(d->probe_force))).string();
      }
      const RunDirectory probe(d->probe);
      dirs.push_back(d->probe), forces.push_back(d->probe_force);
      const std::size_t jobs_before = jobs.size();
      if (!fs::exists(probe.record())) {
        jobs.push_back({self, "branch", d->checkpoint, "--out", d->probe, "--steps", std::to_string(probe_steps),
                        "--set", "tracer.force=" + number(d->probe_force), "--quiet"});
      } else if (!finished(probe.root())) {
        // Cut off by a kill or a signal (whose summary is at the step it reached): finish it.
        jobs.push_back({self, "resume", d->probe, "--quiet"});
      } else {
        // Finished: classified below, or (still decelerating) run on by probe_tau.
        const ProbeState p = probe_state(d->probe, o, d->source.dt);
        if (p.runs_on)
          jobs.push_back(
              {self, "resume", d->probe, "--steps", std::to_string(p.record.target_step + probe_steps), "--quiet"});
      }
      if (jobs.size() > jobs_before) names.push_back(probe.root().filename().string());
    }
    std::fprintf(stderr, "yield: round %d, %zu probe(s) to run (%zu finished earlier), %g tau each\n", round, jobs.size(),
                 open.size() - jobs.size(), o.probe_tau);
    ProcessPool pool(o.workers, "yield");
    pool.run(jobs, names);
    if (!pool.failures().empty()) {
      std::string list;
      for (const std::string& f : pool.failures()) list += "\n  " + f;
      throw RunFailure("yield: probes failed (run the command again to resume them):" + list);
    }
    for (std::size_t i = 0; i < open.size(); ++i) {
      Density& d = *open[i];
      const ProbeState p = probe_state(dirs[i], o, d.source.dt);
      if (p.runs_on) continue;  // runs on next round
      const ProbeVerdict& v = p.verdict;
      (v.stuck ? d.bracket.stuck : d.bracket.flowing) = forces[i];
      d.probes.push_back({{"force", forces[i]},
                          {"dir", dirs[i]},
                          {"tau", p.tau(d.source.dt)},
                          {"window_speed", v.window_speed},
                          {"previous_window_speed", v.previous_speed},
                          {"class", v.stuck ? "stuck" : "flowing"},
                          {"undecided", v.decelerating}});
      d.probe.clear();
    }
  }

  nlohmann::ordered_json j;
  j["stuck_means"] = "the tracer's mean speed through the bed -<v_x - u_x> (u_x: the grains' centre of mass) over the last " + number(o.window_tau) + " tau of a " +
                     number(o.probe_tau) + " tau probe is below " + number(o.stuck_speed) +
                     " d/tau; a probe whose window is over " + number(100 * o.decel) +
                     "% slower than the window before is still decelerating and runs on by " + number(o.probe_tau) +
                     " tau, at most " + std::to_string(o.max_extensions) +
                     " times (then it is classified by its speed and marked undecided)";
  j["options"] = {{"tolerance", o.tolerance}, {"probe_tau", o.probe_tau}, {"window_tau", o.window_tau},
                  {"stuck_speed", o.stuck_speed}, {"decel", o.decel}, {"max_extensions", o.max_extensions}, {"v_low", o.v_low}, {"v_high", o.v_high}};
  j["densities"] = nlohmann::ordered_json::array();
  std::ostringstream csv;
  csv << "phi,F0_direct,F0_stuck,F0_flowing,probes,F0_extrapolated,alpha,fit_points,source\n";
  std::printf("%-8s %-26s %-14s %s\n", "phi", "F0 direct [stuck, flowing]", "extrapolated", "source");
  for (auto& [key, d] : densities) {
    const DensityFit fit = fit_density(d.points, o.v_low, o.v_high);
    nlohmann::ordered_json e;
    e["phi"] = d.phi;
    if (d.source.dir.empty()) {
      e["problem"] = "no run at this density flows (window speed >= " + number(o.stuck_speed) + ")";
    } else {
      e["F0_direct"] = d.bracket.midpoint();
      e["bracket"] = {d.bracket.stuck, d.bracket.flowing};
      e["source"] = {{"run", d.source.dir}, {"force", d.source.force}, {"checkpoint", d.checkpoint},
                     {"step", d.checkpoint_step}};
      e["probes"] = d.probes;
    }
    e["extrapolated"] = {{"F0", fit.ok ? nlohmann::ordered_json(fit.yield_force) : nlohmann::ordered_json()},
                         {"alpha", fit.ok ? nlohmann::ordered_json(fit.alpha) : nlohmann::ordered_json()},
                         {"points", fit.points}};
    j["densities"].push_back(e);
    const std::string direct = d.source.dir.empty() ? "(none flows)"
                                                    : number(d.bracket.midpoint()) + " [" + number(d.bracket.stuck) +
                                                          ", " + number(d.bracket.flowing) + "]";
    std::printf("%-8.4f %-26s %-14s %s\n", d.phi, direct.c_str(), fit.ok ? number(fit.yield_force).c_str() : "-",
                d.source.dir.c_str());
    csv << number(d.phi) << ',' << (d.source.dir.empty() ? "" : number(d.bracket.midpoint())) << ','
        << (d.source.dir.empty() ? "" : number(d.bracket.stuck)) << ','
        << (d.source.dir.empty() ? "" : number(d.bracket.flowing)) << ',' << d.probes.size() << ','
        << (fit.ok ? number(fit.yield_force) : "") << ',' << (fit.ok ? number(fit.alpha) : "") << ',' << fit.points
        << ',' << d.source.dir << '\n';
  }
  write_file_atomically(out / "yield.json", j.dump(2) + "\n");
  write_file_atomically(out / "yield.csv", csv.str());
  std::printf("written %s/yield.{json,csv}\n", out.string().c_str());
  return 0;
}

}  // namespace dragsim
