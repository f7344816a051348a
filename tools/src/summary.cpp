#include "tools/src/summary.hpp"

#include <malloc.h>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "checkpoint/source_version.hpp"
#include "engine/restitution.hpp"
#include "replay/statistics.hpp"
#include "tools/src/perfect_fluid.hpp"
#include "tools/src/run_driver.hpp"
#include "tools/src/scene_setup.hpp"
#include "tools/src/tracer_log.hpp"

namespace dragsim {
using Json = nlohmann::ordered_json;

namespace {
Json number_or_null(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }
}  // namespace

Motion classify_motion(const std::vector<double>& speed, std::size_t begin, double rest_threshold) {
  const std::size_t end = speed.size();
  std::size_t resting = 0;
  for (std::size_t k = begin; k < end; ++k) resting += speed[k] < rest_threshold;
  const double share = end > begin ? static_cast<double>(resting) / (end - begin) : NAN;
  const char* name = !std::isfinite(share) ? "unknown"
                     : share < 0.1         ? "flowing"
                     : share > 0.9         ? "stuck"
                                           : "stick-slip";
  return {name, share};
}

SteadyWindow steady_window(const std::vector<double>& speed, const std::vector<double>& drag, bool velocity_drive) {
  if (velocity_drive) return {mser5_truncation(drag), "drag force (fx_contact)"};
  return {mser5_truncation(speed), "tracer speed (-vx)"};
}

MomentumBalance momentum_balance(const std::vector<double>& wall_fx, const std::vector<double>& plate_fx,
                                 std::size_t begin, double fex, double plate_capacity, bool has_walls,
                                 double wall_friction) {
  const std::size_t end = wall_fx.size();
  MomentumBalance b;
  b.f_ex = -fex;
  b.wall_x = block_average(wall_fx, begin, end).mean;
  b.plate_x = block_average(plate_fx, begin, end).mean;
  b.residual_x = -fex + b.wall_x + b.plate_x;
  if (end <= begin)
    b.flag = "no samples: nothing to judge (the run has no steps yet)";
  else if ((!has_walls || wall_friction == 0.0) && fex > plate_capacity)
    b.flag = "F_ex exceeds what the plate can take (mu g sum m = " + std::to_string(plate_capacity) +
             ") and no wall takes x-momentum: the bed accelerates, there is no steady state";
  else if (fex > 0.0 && std::fabs(b.residual_x) > 0.1 * fex)
    b.flag = "not steady: the x-forces on the bed do not balance (residual over 10% of F_ex); the bed is still "
             "accelerating, so run longer or check the sinks";
  else
    b.flag = "ok";
  return b;
}

std::string write_summary(const Simulation& sim, const Scenario& scenario, const RunDirectory& dir,
                          const RunRecord& record, const LoopStats& stats) {
  const Model& model = sim.model();
  const bool has_tracer = sim.has_tracer();
  const std::vector<TracerRow> rows = read_tracer_log(dir.tracer_csv());
  const AreaFraction phi = area_fraction(sim.bodies(), has_tracer, model.box_x, model.box_y);

  // Steady window: MSER-5 on the series that settles (the tracer speed under a force drive,
  // the drag under a velocity drive, whose speed is constant); means and block errors over it.
  std::vector<double> v_lab, v_rel, drag, wall, plate, speed;
  for (const TracerRow& s : rows) {
    v_lab.push_back(-s.vx);
    speed.push_back(std::hypot(s.vx, s.vy));
    v_rel.push_back(-(s.vx - s.grains_vx));
    drag.push_back(s.fx_contact);
    wall.push_back(s.wall_fx);
    plate.push_back(s.plate_fx);
  }
  const bool velocity_drive = has_tracer && model.tracer_drive == TracerDrive::velocity;
  const SteadyWindow window = steady_window(v_lab, drag, velocity_drive);
  const std::size_t begin = window.begin, end = rows.size();
  const BlockMean V = block_average(v_lab, begin, end), Vr = block_average(v_rel, begin, end);
  const BlockMean F = block_average(drag, begin, end);

  // Effective restitution of each pair type (MODEL.md table).
  const double ms = std::pow(scenario.real("grains.small_diameter"), 2);
  const double ml = std::pow(scenario.real("grains.large_diameter"), 2);
  const double mt = has_tracer ? sim.bodies().mass[0] : 0.0;
  auto e_of = [&](double m_eff) { return restitution_coefficient(model.normal_stiffness, model.normal_damping, m_eff); };
  Json restitution = {{"small_small", e_of(reduced_mass(ms, ms))}, {"small_large", e_of(reduced_mass(ms, ml))},
                      {"large_large", e_of(reduced_mass(ml, ml))}, {"small_wall", e_of(ms)},
                      {"large_wall", e_of(ml)}};
  double e_tracer = NAN;
  if (has_tracer) {
    const auto with_tracer = [&](double m) { return pair_mass_with_tracer(m, mt, velocity_drive); };
    restitution["small_tracer"] = e_of(with_tracer(ms));
    restitution["large_tracer"] = e_of(with_tracer(ml));
    e_tracer = 0.5 * (e_of(with_tracer(ms)) + e_of(with_tracer(ml)));  // 50:50 by number
    restitution["grain_tracer_number_weighted"] = e_tracer;
  }

  Json summary;
  summary["steps"] = sim.step_count();
  summary["time"] = sim.time();
  summary["particles"] = sim.bodies().size();
  summary["grains"] = sim.bodies().size() - (has_tracer ? 1 : 0);
  summary["phi"] = phi.nominal;
  summary["phi_free_area"] = phi.free_area;
  summary["state_digest"] = hex_digest(sim.state_digest());
  summary["threads"] = sim.threads();
  // Where the numbers come from: the code (the run's and this summary's builds) and the input.
  summary["provenance"] = run_provenance(record, scenario.to_toml());
  summary["provenance"]["build"] = build_fingerprint();
  summary["initial_state"] = record.initial_state;
  if (!record.branched_from.empty())
    summary["branched_from"] = {{"checkpoint", record.branched_from}, {"step", record.branched_at_step},
                                {"state_digest", record.branched_digest}};
  const double fex = model.tracer_drive == TracerDrive::force && has_tracer ? model.tracer_force : 0.0;
  // The external force on the whole system along -x: F_ex, or under a velocity drive the
  // drive's force that holds the tracer at V, minus its contact force (the plate never acts
  // on a prescribed tracer), so its time mean over the window is the mean drag.
  const double external = velocity_drive ? F.mean : fex;
  std::ostringstream report;
  if (has_tracer) {
    Json tracer;
    tracer["V_mean"] = number_or_null(V.mean);
    tracer["V_stderr"] = number_or_null(V.stderr_);
    tracer["V_rel_mean"] = number_or_null(Vr.mean);
    tracer["V_rel_stderr"] = number_or_null(Vr.stderr_);
    tracer["F_drag_mean"] = number_or_null(F.mean);
    tracer["F_drag_stderr"] = number_or_null(F.stderr_);
    tracer["F_ex"] = fex;
    tracer["drive"] = velocity_drive ? "velocity" : "force";
    if (velocity_drive) tracer["V_drive"] = model.tracer_velocity;
    tracer["steady_window"] = {
        {"first_step", begin < end ? rows[begin].step : 0},
        {"last_step", end ? rows[end - 1].step : 0},
        {"samples", end - begin},
        {"blocks", (velocity_drive ? F : V).blocks},
        {"series", window.series},
        {"method", std::string("MSER-5 truncation of the ") +
                       (velocity_drive ? "drag-force series (the speed is prescribed)" : "tracer speed series") +
                       " (White 1997), then the mean and the standard error from 16 equal blocks of the remaining "
                       "samples"}};
    // Motion near the yield force, at rest meaning below 1e-4 d/tau. Only flowing runs give a
    // steady mean for the drag law.
    const Motion motion = classify_motion(speed, begin, 1e-4);
    tracer["motion"] = motion.name;
    tracer["resting_fraction"] = number_or_null(motion.resting_fraction);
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
    report << std::setprecision(4) << "tracer: V = " << V.mean << " +- " << V.stderr_ << " (lab), V_rel = " << Vr.mean
           << " +- " << Vr.stderr_ << ", F_drag = " << F.mean << " +- " << F.stderr_ << " (F_ex = " << fex
           << "), steady window from step " << (begin < end ? rows[begin].step : 0) << "\n"
           << "perfect fluid, e = " << e_tracer << " (number-weighted grain-tracer restitution at eta_n = "
           << model.normal_damping << "), theta0 = " << theta0 << " deg: F = " << coefficient / phi.nominal
           << " phi V^2 = " << coefficient * Vr.mean * Vr.mean << " at V_rel; measured F_drag / (phi V_rel^2) = "
           << F.mean / (phi.nominal * Vr.mean * Vr.mean) << "\n";
  }
  {
    double total_mass = 0.0;
    for (double m : sim.bodies().mass) total_mass += m;
    const double plate_capacity = model.plate_friction * model.gravity * total_mass;
    const MomentumBalance mb =
        momentum_balance(wall, plate, begin, external, plate_capacity, model.has_walls(), model.wall_friction);
    Json balance;
    balance["F_ex"] = mb.f_ex;
    balance["external_force"] = velocity_drive ? "the velocity drive's force on the tracer (minus its contact force), "
                                                 "time mean over the window"
                                               : "F_ex on the tracer";
    balance["wall_tangential_x"] = number_or_null(mb.wall_x);
    balance["plate_friction_x"] = number_or_null(mb.plate_x);
    balance["residual_x"] = number_or_null(mb.residual_x);
    balance["meaning"] = "time means over the steady window of the x-forces on the whole bed; in a steady state "
                         "they sum to zero";
    balance["flag"] = mb.flag;
    summary["momentum_balance"] = balance;
    report << "momentum balance: " << mb.flag;
  }
  summary["effective_restitution"] = restitution;
  summary["contact_time_small_small"] = contact_duration(model.normal_stiffness, model.normal_damping, 0.5 * ms);
  summary["loop_steps"] = stats.steps;
  summary["loop_seconds"] = stats.seconds;
  summary["steps_per_second"] = stats.steps / std::max(stats.seconds, 1e-12);
  summary["ns_per_particle_step"] =
      stats.steps ? stats.seconds * 1e9 / (static_cast<double>(stats.steps) * sim.bodies().size()) : 0.0;
  summary["list_rebuilds"] = sim.contacts().rebuild_count();
  summary["threads"] = sim.threads();
  summary["pair_kernel"] = pair_kernel_name(sim.pair_kernel());
  {
    // Resident memory now (freed packing buffers returned first) and at its peak.
    malloc_trim(0);
    std::ifstream status("/proc/self/status");
    std::string line;
    long rss_kb = -1, peak_kb = -1;
    while (std::getline(status, line)) {
      if (line.rfind("VmRSS:", 0) == 0) rss_kb = std::stol(line.substr(6));
      if (line.rfind("VmHWM:", 0) == 0) peak_kb = std::stol(line.substr(6));
    }
    summary["memory"] = {{"rss_bytes", rss_kb * 1024}, {"peak_rss_bytes", peak_kb * 1024},
                         {"rss_bytes_per_particle", rss_kb * 1024.0 / sim.bodies().size()},
                         {"engine_bytes", sim.memory_bytes()},
                         {"engine_bytes_per_particle", static_cast<double>(sim.memory_bytes()) / sim.bodies().size()},
                         {"candidate_pairs", sim.contacts().size()}};
  }
  summary["checkpoint_compression_ratio"] = number_or_null(stats.compression_ratio);
  write_file_atomically(dir.summary(), summary.dump(2) + "\n");
  return report.str();
}

}  // namespace dragsim
