// The drive loop of `dragsim run`. Measurement never feeds back into the trajectory: the
// engine is stepped the same way whatever is sampled or printed.
#include "tools/src/run_command.hpp"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "engine/restitution.hpp"
#include "engine/simulation.hpp"
#include "tools/src/initial_state.hpp"
#include "tools/src/perfect_fluid.hpp"
#include "tools/src/scene_setup.hpp"
#include "tools/src/statistics.hpp"

namespace dragsim {
namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

namespace {

std::atomic<int> stop_signal{0};
extern "C" void on_stop_signal(int sig) { stop_signal = sig; }

struct Sample {
  long step;
  double time, x, y, vx, vy, fx_contact, fy_contact, omega;
  double grains_vx;        // grains' centre-of-mass velocity along x
  double wall_x, plate_x;  // x-momentum sinks
};

std::string hex64(std::uint64_t v) {
  std::ostringstream s;
  s << std::hex << std::setw(16) << std::setfill('0') << v;
  return s.str();
}

Json number_or_null(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }

// Refuses to continue from a state that has blown up, naming the likely cause.
void check_stability(const Simulation& sim, double contact_time) {
  const Bodies& b = sim.bodies();
  for (std::size_t i = 0; i < b.size(); ++i) {
    if (!std::isfinite(b.x[i] + b.y[i] + b.vx[i] + b.vy[i] + b.omega[i])) {
      std::ostringstream msg;
      msg << "the state blew up at step " << sim.step_count() << ": body " << i
          << " has a non-finite position or velocity. Likely cause: dt too large for k_n and m: "
             "contact time is " << contact_time << ", dt is " << sim.model().dt;
      throw RunFailure(msg.str());
    }
  }
  const double overlap = sim.largest_overlap();
  if (overlap > 0.5) {
    std::ostringstream msg;
    msg << "the state blew up at step " << sim.step_count() << ": an overlap of " << overlap
        << " d (over half a small grain). Likely cause: dt too large for k_n and m (contact time is "
        << contact_time << ", dt is " << sim.model().dt << ") or a force too large for k_n";
    throw RunFailure(msg.str());
  }
}

class Progress {
 public:
  Progress(long total, bool enabled) : total_(total), tty_(enabled && isatty(STDERR_FILENO)),
                                       enabled_(enabled), start_(Clock::now()), last_(start_) {}
  void update(long step, double v, double drag) {
    const auto now = Clock::now();
    const double since = std::chrono::duration<double>(now - last_).count();
    const int decile = static_cast<int>(10 * step / std::max(total_, 1L));
    const bool print = tty_ ? since >= 0.5 : decile > last_decile_;
    if (!enabled_ || !print) return;
    last_ = now;
    last_decile_ = decile;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = step / std::max(elapsed, 1e-9);
    std::fprintf(stderr, "%sstep %ld/%ld (%3.0f%%)  %.0f steps/s  ETA %.0f s  V=%.4f  F_drag=%.4f%s",
                 tty_ ? "\r" : "", step, total_, 100.0 * step / total_, rate, (total_ - step) / rate, v, drag,
                 tty_ ? "   " : "\n");
  }
  void finish() {
    if (tty_) std::fprintf(stderr, "\n");
  }

 private:
  using Clock = std::chrono::steady_clock;
  long total_;
  bool tty_, enabled_;
  Clock::time_point start_, last_;
  int last_decile_ = 0;
};

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  out.flush();
  if (!out) throw RunFailure("cannot write " + path.string() + " (disk full or not writable?)");
}

}  // namespace

int run_command(const RunOptions& options) {
  Scenario scenario = Scenario::from_file(options.scenario_path);
  for (const std::string& o : options.overrides) scenario.apply_override(o);
  if (options.steps >= 0) scenario.set("run.steps", static_cast<std::int64_t>(options.steps));
  if (options.threads >= 1) scenario.set("run.threads", static_cast<std::int64_t>(options.threads));
  const Model model = scenario.model();
  const long steps = scenario.integer("run.steps");
  const int threads = static_cast<int>(scenario.integer("run.threads"));
  const long sample_every = scenario.integer("output.sample_every");

  const fs::path out(options.out_dir);
  if (fs::exists(out) && !options.force)
    throw InputError("output directory " + out.string() + " exists; choose another or pass --force to overwrite");
  std::error_code ec;
  const bool created = !fs::exists(out);
  fs::create_directories(out, ec);
  if (ec || !fs::is_directory(out)) throw InputError("cannot create output directory " + out.string() + ": " + ec.message());
  write_text(out / "scenario.toml", scenario.to_toml());
  std::ofstream log(out / "log.txt");
  auto say = [&](const std::string& line) {
    log << line << "\n";
    log.flush();
    if (!options.quiet) std::fprintf(stderr, "%s\n", line.c_str());
  };

  SceneSetup setup;
  try {
    setup = build_scene(scenario, options.initial_file);
  } catch (...) {
    // Bad input found while building the scene (an unreachable phi, a malformed file):
    // leave no half-made run directory behind, so the same command can be re-run.
    if (created) {
      log.close();
      fs::remove_all(out, ec);
    }
    throw;
  }
  const AreaFraction phi = area_fraction(setup.bodies, setup.has_tracer, model.box_x, model.box_y);
  {
    std::ostringstream m;
    m << "scene: " << setup.grains << " grains" << (setup.has_tracer ? " + tracer" : "") << " in " << model.box_x
      << " x " << model.box_y << ", phi = " << phi.nominal << " (free area " << phi.free_area << "), from "
      << setup.source;
    if (setup.packing_iterations) m << " (" << setup.packing_iterations << " FIRE iterations, " << setup.packing_seconds << " s)";
    m << ", largest overlap " << setup.packing_overlap;
    say(m.str());
    if (!options.initial_file.empty() && setup.has_tracer)
      say("removed " + std::to_string(setup.removed_by_tracer) + " grains that overlapped the tracer's disk");
  }

  const double small_mass = std::pow(scenario.real("grains.small_diameter"), 2);
  const double contact_time = contact_duration(model.normal_stiffness, model.normal_damping, 0.5 * small_mass);
  Simulation sim(model, std::move(setup.bodies), setup.has_tracer, threads);
  const std::size_t bodies = sim.bodies().size();

  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  std::vector<Sample> samples;
  samples.reserve(steps / sample_every + 2);
  Progress progress(steps, !options.quiet);
  double window_v = 0.0, window_f = 0.0;
  long window_n = 0;
  const long stability_every = std::max(1000L, sample_every);
  const auto loop_start = std::chrono::steady_clock::now();
  long done = 0;
  for (; done < steps && !stop_signal; ++done) {
    sim.step();
    const long step = sim.step_count();
    if (step % sample_every == 0 || done + 1 == steps) {
      const Bodies& b = sim.bodies();
      const ForceBalance f = sim.force_balance();
      double gvx = 0.0, gvy = 0.0;
      sim.grain_mean_velocity(gvx, gvy);
      const int t = setup.has_tracer ? 0 : -1;
      Sample s{step, sim.time(), t >= 0 ? b.x[0] + model.box_x * b.image_x[0] : NAN, t >= 0 ? b.y[0] : NAN,
               t >= 0 ? b.vx[0] : NAN, t >= 0 ? b.vy[0] : NAN, f.tracer_contact_x, f.tracer_contact_y,
               t >= 0 ? b.omega[0] : NAN, gvx, f.wall_x, f.plate_x};
      samples.push_back(s);
      window_v += -s.vx;
      window_f += s.fx_contact;
      ++window_n;
      if (window_n >= 50 || done + 1 == steps) {
        progress.update(step, window_v / window_n, window_f / window_n);
        window_v = window_f = 0.0;
        window_n = 0;
      }
    }
    if (step % stability_every == 0) check_stability(sim, contact_time);
  }
  const double loop_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - loop_start).count();
  progress.finish();
  check_stability(sim, contact_time);
  const bool interrupted = done < steps;
  if (interrupted) say("stopped by signal " + std::to_string(stop_signal.load()) + " after step " + std::to_string(sim.step_count()));

  // tracer.csv: one row per sample; x is unwrapped (continuous across the periodic box).
  {
    std::ofstream csv(out / "tracer.csv");
    csv << "step,time,x,y,vx,vy,fx_contact,fy_contact,omega\n";
    csv << std::setprecision(17);
    for (const Sample& s : samples)
      csv << s.step << "," << s.time << "," << s.x << "," << s.y << "," << s.vx << "," << s.vy << ","
          << s.fx_contact << "," << s.fy_contact << "," << s.omega << "\n";
    csv.flush();
    if (!csv) throw RunFailure("cannot write tracer.csv (disk full?)");
  }

  // Steady window: MSER-5 on the tracer speed; means and block errors over it.
  std::vector<double> v_lab, v_rel, drag, wall, plate;
  for (const Sample& s : samples) {
    v_lab.push_back(-s.vx);
    v_rel.push_back(-(s.vx - s.grains_vx));
    drag.push_back(s.fx_contact);
    wall.push_back(s.wall_x);
    plate.push_back(s.plate_x);
  }
  const std::size_t begin = mser5_truncation(v_lab), end = samples.size();
  const BlockMean V = block_average(v_lab, begin, end), Vr = block_average(v_rel, begin, end);
  const BlockMean F = block_average(drag, begin, end);
  const BlockMean W = block_average(wall, begin, end), P = block_average(plate, begin, end);

  // Effective restitution of each pair type (MODEL.md table).
  const double ms = small_mass, ml = std::pow(scenario.real("grains.large_diameter"), 2);
  const double mt = setup.has_tracer ? sim.bodies().mass[0] : 0.0;
  const double k = model.normal_stiffness, eta = model.normal_damping;
  auto e_of = [&](double m_eff) { return restitution_coefficient(k, eta, m_eff); };
  Json restitution = {{"small_small", e_of(reduced_mass(ms, ms))},
                      {"small_large", e_of(reduced_mass(ms, ml))},
                      {"large_large", e_of(reduced_mass(ml, ml))},
                      {"small_wall", e_of(ms)},
                      {"large_wall", e_of(ml)}};
  double e_tracer = NAN;
  if (setup.has_tracer) {
    restitution["small_tracer"] = e_of(reduced_mass(ms, mt));
    restitution["large_tracer"] = e_of(reduced_mass(ml, mt));
    e_tracer = 0.5 * (e_of(reduced_mass(ms, mt)) + e_of(reduced_mass(ml, mt)));  // 50:50 by number
    restitution["grain_tracer_number_weighted"] = e_tracer;
  }

  Json summary;
  summary["dragsim_version"] = "0.1.0";
  summary["steps"] = sim.step_count();
  summary["interrupted"] = interrupted;
  summary["time"] = sim.time();
  summary["particles"] = bodies;
  summary["grains"] = setup.grains;
  summary["phi"] = phi.nominal;
  summary["phi_free_area"] = phi.free_area;
  summary["state_digest"] = hex64(sim.state_digest());
  summary["threads"] = threads;
  summary["initial_state"] = {{"source", setup.source}, {"fire_iterations", setup.packing_iterations},
                              {"largest_overlap", setup.packing_overlap}, {"seconds", setup.packing_seconds},
                              {"removed_by_tracer", setup.removed_by_tracer}};
  const double fex = model.tracer_drive == TracerDrive::force && setup.has_tracer ? model.tracer_force : 0.0;
  if (setup.has_tracer) {
    Json tracer;
    tracer["V_mean"] = number_or_null(V.mean);
    tracer["V_stderr"] = number_or_null(V.stderr_);
    tracer["V_rel_mean"] = number_or_null(Vr.mean);
    tracer["V_rel_stderr"] = number_or_null(Vr.stderr_);
    tracer["F_drag_mean"] = number_or_null(F.mean);
    tracer["F_drag_stderr"] = number_or_null(F.stderr_);
    tracer["F_ex"] = fex;
    tracer["steady_window"] = {
        {"first_step", begin < end ? samples[begin].step : 0},
        {"last_step", end ? samples[end - 1].step : 0},
        {"samples", end - begin},
        {"blocks", V.blocks},
        {"method", "MSER-5 truncation of the tracer speed series (White 1997), then the mean and the standard "
                   "error from 16 equal blocks of the remaining samples"}};
    summary["tracer"] = tracer;

    const bool frictional = model.frictional_grains();
    const double theta0 = frictional ? 70.0 : 80.0;
    const double rho = 4.0 * phi.nominal / M_PI;
    const double D = 2.0 * sim.bodies().radius[0];
    const double coefficient = perfect_fluid_drag_coefficient(e_tracer, theta0, D, rho);
    summary["perfect_fluid"] = {
        {"e_used", e_tracer},
        {"e_meaning", "number-weighted grain-tracer restitution at this eta_n (MODEL.md)"},
        {"theta0_deg", theta0},
        {"theta0_source", frictional ? "paper's value for frictional grains" : "paper's value for frictionless grains"},
        {"F_over_phi_per_V2", coefficient / phi.nominal},
        {"F_drag_at_V_rel", number_or_null(coefficient * Vr.mean * Vr.mean)},
        {"V_at_F_drag", number_or_null(F.mean > 0 ? std::sqrt(F.mean / coefficient) : NAN)}};
  }
  {
    Json balance;
    balance["F_ex"] = -fex;
    balance["wall_tangential_x"] = number_or_null(W.mean);
    balance["plate_friction_x"] = number_or_null(P.mean);
    balance["residual_x"] = number_or_null(-fex + W.mean + P.mean);
    balance["meaning"] = "time means over the steady window of the x-forces on the whole bed; in a steady state "
                         "they sum to zero";
    std::string flag = "ok";
    double total_mass = 0.0;
    for (double m : sim.bodies().mass) total_mass += m;
    const double plate_capacity = model.plate_friction * model.gravity * total_mass;
    if (!model.has_walls() || model.wall_friction == 0.0) {
      if (fex > plate_capacity)
        flag = "F_ex exceeds what the plate can take (mu g sum m = " + std::to_string(plate_capacity) +
               ") and no wall takes x-momentum: the bed accelerates, there is no steady state";
    }
    if (flag == "ok" && fex > 0.0 && std::fabs(-fex + W.mean + P.mean) > 0.1 * fex)
      flag = "not steady: the x-forces on the bed do not balance (residual over 10% of F_ex); the bed is still "
             "accelerating, so run longer or check the sinks";
    balance["flag"] = flag;
    summary["momentum_balance"] = balance;
  }
  summary["effective_restitution"] = restitution;
  summary["contact_time_small_small"] = contact_time;
  summary["loop_seconds"] = loop_seconds;
  summary["steps_per_second"] = done / std::max(loop_seconds, 1e-12);
  summary["ns_per_particle_step"] = done ? loop_seconds * 1e9 / (static_cast<double>(done) * bodies) : 0.0;
  summary["list_rebuilds"] = sim.contacts().rebuild_count();
  write_text(out / "summary.json", summary.dump(2) + "\n");

  if (setup.has_tracer && std::isfinite(V.mean)) {
    const Json& pf = summary["perfect_fluid"];
    std::ostringstream r;
    r << std::setprecision(4) << "tracer: V = " << V.mean << " +- " << V.stderr_ << " (lab), V_rel = " << Vr.mean
      << " +- " << Vr.stderr_ << ", F_drag = " << F.mean << " +- " << F.stderr_ << " (F_ex = " << fex << ")\n"
      << "perfect fluid, e = " << e_tracer << " (number-weighted grain-tracer restitution at eta_n = "
      << model.normal_damping << "), theta0 = " << pf["theta0_deg"].get<double>()
      << " deg: F = " << pf["F_over_phi_per_V2"].get<double>() << " phi V^2 = "
      << pf["F_drag_at_V_rel"].get<double>() << " at V_rel; measured F_drag / (phi V_rel^2) = "
      << F.mean / (phi.nominal * Vr.mean * Vr.mean);
    say(r.str());
  }
  std::ostringstream m;
  m << std::setprecision(5) << "done: " << sim.step_count() << " steps in " << loop_seconds << " s ("
    << summary["ns_per_particle_step"].get<double>() << " ns per particle-step), digest " << hex64(sim.state_digest());
  say(m.str());
  if (interrupted) {
    say("interrupted: the summary covers the steps run so far");
    return 1;
  }
  return 0;
}

}  // namespace dragsim
