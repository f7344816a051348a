// The sweep driver. Runs are separate `dragsim` processes (this binary), so a crash or a
// refusal in one point never takes the others down, and the table is the same whatever
// order the pool finishes in: it is built from the run directories, sorted by grid point.
#include "tools/src/sweep.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <toml++/toml.h>
#include <vector>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/run_directory.hpp"
#include "checkpoint/scenario.hpp"
#include "replay/subprocess.hpp"
#include "tools/src/initial_state.hpp"
#include "tools/src/process_pool.hpp"
#include "tools/src/run_command.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

struct Manifest {
  fs::path scenario, out;
  std::vector<double> phi, force, velocity, friction;  // force or velocity: the drive's grid
  bool by_velocity = false;  // tracer.drive = "velocity" at each tracer.velocity
  std::vector<std::int64_t> seed;
  std::int64_t steps = 0;
  std::vector<std::string> set;
};

template <class T>
std::vector<T> list_of(const toml::table& t, const char* key, const std::string& where, bool required) {
  std::vector<T> v;
  const toml::array* a = t[key].as_array();
  if (!a) {
    if (required) throw InputError(where + ": [sweep] needs a list " + key);
    return v;
  }
  for (const toml::node& n : *a) {
    if constexpr (std::is_same_v<T, double>) {
      if (auto x = n.value<double>()) v.push_back(*x);
      else throw InputError(where + ": " + key + " must hold numbers");
    } else if constexpr (std::is_same_v<T, std::int64_t>) {
      if (auto x = n.value<std::int64_t>()) v.push_back(*x);
      else throw InputError(where + ": " + key + " must hold integers");
    } else {
      if (auto x = n.value<std::string>()) v.push_back(*x);
      else throw InputError(where + ": " + key + " must hold strings");
    }
  }
  if (required && v.empty()) throw InputError(where + ": " + key + " is empty");
  return v;
}

Manifest read_manifest(const std::string& path) {
  toml::table doc;
  try {
    doc = toml::parse_file(path);
  } catch (const std::exception& e) {
    throw InputError(path + ": " + e.what());
  }
  const toml::table* t = doc["sweep"].as_table();
  if (!t) throw InputError(path + ": no [sweep] table");
  for (const auto& entry : *t) {
    const std::string key(entry.first.str());  // (clang 14 cannot capture structured bindings)
    static const char* known[] = {"scenario", "out", "phi", "force", "velocity", "seed", "friction", "steps", "set"};
    if (std::find_if(std::begin(known), std::end(known), [&](const char* k) { return key == k; }) == std::end(known))
      throw InputError(path + ": unknown key sweep." + key);
  }
  const fs::path base = fs::path(path).parent_path();
  Manifest m;
  const auto scenario = (*t)["scenario"].value<std::string>();
  const auto out = (*t)["out"].value<std::string>();
  const auto steps = (*t)["steps"].value<std::int64_t>();
  if (!scenario || !out || !steps) throw InputError(path + ": [sweep] needs scenario, out and steps");
  m.scenario = base / *scenario;
  m.out = base / *out;
  m.steps = *steps;
  m.phi = list_of<double>(*t, "phi", path, true);
  // A drag law is swept in the force (V the noisy variable) or in the velocity (F the noisy one).
  m.by_velocity = t->contains("velocity");
  if (m.by_velocity && t->contains("force"))
    throw InputError(path + ": [sweep] varies force or velocity, not both (a run has one drive)");
  if (m.by_velocity)
    m.velocity = list_of<double>(*t, "velocity", path, true);
  else
    m.force = list_of<double>(*t, "force", path, true);
  m.seed = list_of<std::int64_t>(*t, "seed", path, true);
  m.friction = list_of<double>(*t, "friction", path, false);
  m.set = list_of<std::string>(*t, "set", path, false);
  if (!fs::exists(m.scenario)) throw InputError(path + ": scenario " + m.scenario.string() + " does not exist");
  if (m.steps < 1) throw InputError(path + ": steps must be at least 1");
  // Every override must be a valid scenario setting before anything runs.
  Scenario check = Scenario::from_file(m.scenario.string());
  check.apply_overrides(m.set);
  return m;
}

std::string tag(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

namespace {

struct Point { double phi, drive, friction; std::int64_t seed; fs::path dir; std::string name; };  // drive: F_ex or V

struct Plan {
  std::vector<std::vector<std::string>> packing_jobs, point_jobs;
  std::vector<std::string> packing_names, point_names;
  std::vector<Point> points;
};

// The step a finished run reached (its summary's), or -1 when it has no summary.
long finished_steps(const fs::path& dir) {
  std::ifstream in(dir / "summary.json");
  if (!in) return -1;
  try {
    return nlohmann::json::parse(in).at("steps").get<long>();
  } catch (const std::exception&) {
    return -1;  // unreadable: the run is resumed, which rewrites its summary
  }
}

// What a point's directory needs now, for the manifest's steps: nothing (empty: it finished
// there or beyond), an extension of its finished run from the last checkpoint (bitwise the
// longer run, at the cost of the difference; resume's --steps is an absolute step, and points
// branch from step 0 of their packing, so it equals the manifest's steps), a resume of a run
// that stopped part-way (killed or preempted), or `start`, its branch from the packing.
std::vector<std::string> point_job_now(const Manifest& m, const std::string& self, const fs::path& dir,
                                       std::vector<std::string> start) {
  const long finished = finished_steps(dir);
  if (finished >= m.steps) return {};
  if (finished >= 0) return {self, "resume", dir.string(), "--quiet", "--steps", std::to_string(m.steps)};
  if (fs::exists(dir / "run.json") && fs::exists(dir / "checkpoints")) return {self, "resume", dir.string(), "--quiet"};
  return start;
}

// Every job of the sweep, in a fixed order. With `pending_only`, finished work is left out
// (what a local run or a resume needs); without it, the full list (what array tasks index).
Plan plan(const Manifest& m, const std::string& self, bool pending_only) {
  Plan p;
  const std::vector<double> frictions = m.friction.empty() ? std::vector<double>{NAN} : m.friction;
  auto packing_dir = [&](double phi, std::int64_t seed) {
    return m.out / ("packing_phi" + tag(phi) + "_seed" + std::to_string(seed));
  };
  // One packing per (phi, seed): a run of 0 steps, whose step-0 checkpoint is the start.
  for (double phi : m.phi)
    for (std::int64_t seed : m.seed) {
      const fs::path dir = packing_dir(phi, seed);
      if (pending_only && fs::exists(dir / "checkpoints/step_000000000000.h5")) continue;
      std::vector<std::string> job = {self, "run", m.scenario.string(), "--out", dir.string(), "--force", "--quiet",
                                      "--steps", "0", "--set", "grains.phi=" + tag(phi), "--set",
                                      "run.seed=" + std::to_string(seed)};
      for (const std::string& s : m.set) job.insert(job.end(), {"--set", s});
      p.packing_jobs.push_back(job);
      p.packing_names.push_back(dir.filename().string());
    }
  // Every grid point branches from its packing; a stopped point is resumed.
  for (double phi : m.phi)
    for (double drive : m.by_velocity ? m.velocity : m.force)
      for (double mu : frictions)
        for (std::int64_t seed : m.seed) {
          const std::string name = "phi" + tag(phi) + (m.by_velocity ? "_V" : "_F") + tag(drive) +
                                   (std::isnan(mu) ? "" : "_mu" + tag(mu)) + "_seed" + std::to_string(seed);
          const fs::path dir = m.out / name;
          p.points.push_back({phi, drive, mu, seed, dir, name});
          std::vector<std::string> job = {self, "branch",
                                          (packing_dir(phi, seed) / "checkpoints/step_000000000000.h5").string(),
                                          "--out", dir.string(), "--force", "--quiet", "--steps",
                                          std::to_string(m.steps)};
          if (m.by_velocity)
            job.insert(job.end(), {"--set", "tracer.drive=velocity", "--set", "tracer.velocity=" + tag(drive)});
          else
            job.insert(job.end(), {"--set", "tracer.force=" + tag(drive)});
          if (!std::isnan(mu)) job.insert(job.end(), {"--set", "grains.mu_s=" + tag(mu)});
          if (pending_only) {
            job = point_job_now(m, self, dir, std::move(job));
            if (job.empty()) continue;  // finished (a point that ran longer than asked is kept)
          }
          p.point_jobs.push_back(job);
          p.point_names.push_back(name);
        }
  return p;
}

// The results table, from the run directories in grid order: the same bytes whoever ran them.
int write_table(const Manifest& m, const std::vector<Point>& points, std::size_t failed) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  std::ostringstream csv;
  // A velocity sweep's table names its drive column "velocity" and adds the drag's error (F
  // is its noisy variable); a force sweep's is as it always was.
  const char* drive = m.by_velocity ? "velocity" : "force";
  csv << std::setprecision(17) << "phi," << drive << ",friction,seed,V_mean,V_stderr,V_rel_mean,F_drag_mean,"
      << (m.by_velocity ? "F_drag_stderr," : "") << "steps,state_digest,dir\n";
  long missing = 0, stopped = 0;
  for (const Point& p : points) {
    std::ifstream in(p.dir / "summary.json");
    if (!in) {
      ++missing;
      continue;
    }
    const nlohmann::json s = nlohmann::json::parse(in);
    // A run stopped by a signal writes its summary at the step it reached: not a result yet.
    if (s.at("steps").get<long>() < m.steps) {
      ++missing, ++stopped;
      continue;
    }
    const auto& t = s.at("tracer");
    auto num = [](const nlohmann::json& v) { return v.is_number() ? v.get<double>() : NAN; };
    csv << p.phi << "," << p.drive << "," << (std::isnan(p.friction) ? std::string("") : tag(p.friction)) << ","
        << p.seed << "," << num(t.at("V_mean")) << "," << num(t.at("V_stderr")) << "," << num(t.at("V_rel_mean"))
        << "," << num(t.at("F_drag_mean")) << ",";
    if (m.by_velocity) csv << num(t.at("F_drag_stderr")) << ",";
    csv << s.at("steps").get<long>() << ","
        << s.at("state_digest").get<std::string>() << "," << p.name << "\n";
    nlohmann::ordered_json row = {{"phi", p.phi}, {drive, p.drive},
                    {"friction", std::isnan(p.friction) ? nlohmann::ordered_json(nullptr) : nlohmann::ordered_json(p.friction)},
                    {"seed", p.seed}, {"V_mean", t.at("V_mean")}, {"V_stderr", t.at("V_stderr")},
                    {"V_rel_mean", t.at("V_rel_mean")}, {"F_drag_mean", t.at("F_drag_mean")},
                    {"steps", s.at("steps")}, {"state_digest", s.at("state_digest")}, {"dir", p.name}};
    if (m.by_velocity) row["F_drag_stderr"] = t.at("F_drag_stderr");
    rows.push_back(row);
  }
  write_file_atomically(m.out / "results.csv", csv.str());
  write_file_atomically(m.out / "results.json", rows.dump(2) + "\n");
  std::printf("sweep: %zu points, %ld missing (%ld stopped before their last step), %zu failed; table in "
              "%s/results.{csv,json}\n", points.size(), missing, stopped,
              failed, m.out.c_str());
  return failed == 0 && missing == 0 ? 0 : 1;
}

std::string quoted(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

}  // namespace

int sweep_command(const SweepOptions& o) {
  const Manifest m = read_manifest(o.manifest);
  const std::string self = fs::read_symlink("/proc/self/exe").string();
  fs::create_directories(m.out);
  if (o.collect) return write_table(m, plan(m, self, false).points, 0);
  if (!o.task.empty()) {
    // One job of the full list, as a Slurm array task runs it: "packing:K" or "point:K".
    const Plan p = plan(m, self, false);
    const auto colon = o.task.find(':');
    const std::string kind = o.task.substr(0, colon);
    const long k = colon == std::string::npos ? -1 : std::atol(o.task.c_str() + colon + 1);
    const auto& jobs = kind == "packing" ? p.packing_jobs : p.point_jobs;
    if ((kind != "packing" && kind != "point") || k < 0 || k >= static_cast<long>(jobs.size()))
      throw InputError("--task " + o.task + ": expected packing:K (K < " + std::to_string(p.packing_jobs.size()) +
                       ") or point:K (K < " + std::to_string(p.point_jobs.size()) + ")");
    std::vector<std::string> job = jobs[k];
    if (kind == "point") {  // done, extended, resumed or started, as a local sweep does
      job = point_job_now(m, self, p.points[static_cast<std::size_t>(k)].dir, std::move(job));
      if (job.empty()) return 0;
    }
    return run_program(job) == 0 ? 0 : 1;
  }
  if (!o.emit_slurm.empty()) {
    const Plan p = plan(m, self, false);
    std::ostringstream s;
    const std::string sweep = quoted(self) + " sweep " + quoted(fs::absolute(o.manifest).string());
    const std::string log = quoted((fs::absolute(m.out) / "slurm-%A_%a.log").string());
    s << "#!/bin/bash\n# Submits the sweep of " << o.manifest << " as two Slurm job arrays: the "
      << p.packing_jobs.size() << " packings, then the " << p.point_jobs.size() << " grid points.\n"
      << "# When both are done: dragsim collect " << o.manifest << "\nset -euo pipefail\n"
      << "pack=$(sbatch --parsable --job-name=dragsim-pack --output=" << log << " --array=0-"
      << p.packing_jobs.size() - 1 << " --wrap \"" << sweep << " --task packing:\\$SLURM_ARRAY_TASK_ID\")\n"
      << "points=$(sbatch --parsable --job-name=dragsim-points --dependency=afterok:${pack%%;*} --output=" << log
      << " --array=0-" << p.point_jobs.size() - 1 << " --wrap \"" << sweep
      << " --task point:\\$SLURM_ARRAY_TASK_ID\")\necho \"submitted packings $pack, points $points\"\n";
    write_file_atomically(o.emit_slurm, s.str());
    fs::permissions(o.emit_slurm, fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add);
    std::printf("wrote %s: %zu packing tasks, then %zu point tasks\n", o.emit_slurm.c_str(), p.packing_jobs.size(),
                p.point_jobs.size());
    return 0;
  }
  Plan p = plan(m, self, true);
  ProcessPool packings(o.workers, "sweep");
  packings.run(p.packing_jobs, p.packing_names);
  if (!packings.failures().empty()) {
    for (const std::string& f : packings.failures()) std::fprintf(stderr, "sweep: packing failed: %s\n", f.c_str());
    throw RunFailure("sweep: " + std::to_string(packings.failures().size()) + " packing(s) failed");
  }
  ProcessPool runs(o.workers, "sweep");
  runs.run(p.point_jobs, p.point_names);
  return write_table(m, p.points, runs.failures().size());
}

std::string sweep_output_dir(const std::string& manifest) { return read_manifest(manifest).out.string(); }

}  // namespace dragsim
