// Sampling by replay, so any window of any finished run can be analysed. theta is folded
// about the x axis (theta -> 2 pi - theta with u_theta -> -u_theta); the ring's grains are
// counted with their centre, velocities taken in the tracer's frame. The bootstrap resamples
// whole runs (seeds) when there are several, else ten consecutive time blocks of the one run.
#include "tools/src/surface.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "engine/rng.hpp"
#include "engine/simulation.hpp"
#include "tools/src/initial_state.hpp"
#include "tools/src/replay_commands.hpp"
#include "tools/src/run_command.hpp"
#include "tools/src/run_directory.hpp"
#include "tools/src/separation.hpp"
#include "tools/src/statistics.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

// Sums per theta bin for one group of samples (a run, or a time block of it).
struct Profile {
  std::vector<double> count, ur, ut, force;
  long samples = 0;
  double speed = 0.0;  // sum of the tracer speed |V| over samples
  explicit Profile(int bins) : count(bins, 0.0), ur(bins, 0.0), ut(bins, 0.0), force(bins, 0.0) {}
  void add(const Profile& o) {
    for (std::size_t k = 0; k < count.size(); ++k) {
      count[k] += o.count[k];
      ur[k] += o.ur[k];
      ut[k] += o.ut[k];
      force[k] += o.force[k];
    }
    samples += o.samples;
    speed += o.speed;
  }
};

struct Means { std::vector<double> theta, count, ur, ut, pressure; double speed; };

Means means(const Profile& p, double radius) {
  const int bins = static_cast<int>(p.count.size());
  const double width = M_PI / bins;
  Means m;
  m.speed = p.samples ? p.speed / p.samples : NAN;
  for (int k = 0; k < bins; ++k) {
    m.theta.push_back((k + 0.5) * width);
    m.count.push_back(p.count[k]);
    m.ur.push_back(p.count[k] > 0 ? p.ur[k] / p.count[k] : NAN);  // empty cavity bins: undefined
    m.ut.push_back(p.count[k] > 0 ? p.ut[k] / p.count[k] : NAN);
    // Force per unit arc length; both halves fold onto one bin, hence 2 a dtheta.
    m.pressure.push_back(p.samples ? p.force[k] / (p.samples * 2.0 * radius * width) : NAN);
  }
  return m;
}

}  // namespace

int surface_command(const std::vector<std::string>& dirs, const SurfaceOptions& o) {
  if (dirs.empty()) throw InputError("surface: give at least one run directory");
  if (o.bins < 4 || o.every < 1 || o.to < o.from) throw InputError("surface: need --bins >= 4, --every >= 1, --to >= --from");
  std::vector<Profile> groups;  // runs, or time blocks of a single run
  double tracer_radius = 0.0, phi_sum = 0.0;
  for (const std::string& dir : dirs) {
    ReplayedState r = replay_to(dir, std::max(o.from, 1L), 1, true);
    Simulation& sim = r.sim;
    if (!sim.has_tracer()) throw InputError(dir + " has no tracer");
    const Bodies& b = sim.bodies();
    const double a = b.radius[0];
    double d = INFINITY;  // the small grains' diameter
    for (std::size_t i = 1; i < b.size(); ++i) d = std::min(d, 2.0 * b.radius[i]);
    tracer_radius = a;
    double grain_area = 0.0;
    for (std::size_t i = 1; i < b.size(); ++i) grain_area += M_PI * b.radius[i] * b.radius[i];
    phi_sum += grain_area / (sim.model().box_x * sim.model().box_y);
    const double r_in = a + 0.5 * d, r_out = a + d;  // MODEL.md's ring, d the small diameter
    const long per_block = std::max(1L, ((o.to - o.from) / o.every + 1) / 10);
    Profile current(o.bins);
    long in_block = 0;
    std::vector<ChainContact> chain;
    for (long step = first_sampled_step(sim.step_count(), o.from, o.every); step <= o.to; step += o.every) {
      if (step > sim.step_count()) sim.advance(step - sim.step_count());
      const double vtx = b.vx[0], vty = b.vy[0];
      for (std::size_t i = 1; i < b.size(); ++i) {
        double x, y;
        sim.separation(static_cast<std::uint32_t>(i), 0, x, y);
        const double r = std::sqrt(x * x + y * y);
        if (r < r_in || r > r_out) continue;
        double th = std::atan2(y, x);
        const double vx = b.vx[i] - vtx, vy = b.vy[i] - vty;
        double ur = (vx * x + vy * y) / r, ut = (-vx * y + vy * x) / r;
        if (th < 0.0) {  // fold: the lower half mirrors the upper one
          th = -th;
          ut = -ut;
        }
        const int k = std::min(o.bins - 1, static_cast<int>(th / (M_PI / o.bins)));
        current.count[k] += 1.0;
        current.ur[k] += ur;
        current.ut[k] += ut;
      }
      sim.force_chain(chain);
      for (const ChainContact& c : chain) {
        if (c.first != 0) break;  // the tracer's pairs come first (it is body 0)
        const std::uint32_t j = c.second;
        double x, y;
        sim.separation(j, 0, x, y);
        const double th = std::fabs(std::atan2(y, x));
        const int k = std::min(o.bins - 1, static_cast<int>(th / (M_PI / o.bins)));
        current.force[k] += c.normal_force;  // repulsive normal force the grain presses with
      }
      current.samples += 1;
      current.speed += std::sqrt(vtx * vtx + vty * vty);
      if (dirs.size() == 1 && ++in_block == per_block) {
        groups.push_back(current);
        current = Profile(o.bins);
        in_block = 0;
      }
    }
    if (dirs.size() > 1 || current.samples > 0) groups.push_back(current);
  }
  Profile total(o.bins);
  for (const Profile& g : groups) total.add(g);
  if (total.samples == 0) throw InputError("surface: no sample in the window");
  const Means m = means(total, tracer_radius);
  const SeparationFit fit = fit_separation_angle(m.theta, m.ut, m.count);

  // Bootstrap: resample the groups with replacement (seeded, so the error bar repeats).
  Rng rng(2026);
  std::vector<double> angles;
  for (int rep = 0; rep < 200 && groups.size() > 1; ++rep) {
    Profile resampled(o.bins);
    for (std::size_t g = 0; g < groups.size(); ++g) resampled.add(groups[rng.below(groups.size())]);
    const Means mr = means(resampled, tracer_radius);
    angles.push_back(fit_separation_angle(mr.theta, mr.ut, mr.count).theta0);
  }
  const double theta0_err = sample_standard_deviation(angles);

  const fs::path stem = o.out.empty() ? fs::path(dirs[0]) / "surface" /
                                            ("surface_" + std::to_string(o.from) + "_" + std::to_string(o.to))
                                      : fs::path(o.out);
  fs::create_directories(stem.parent_path());
  const double phi = phi_sum / dirs.size(), rho = 4.0 * phi / M_PI;
  {
    std::ostringstream csv;
    csv << std::setprecision(10) << "theta_deg,count,u_r,u_theta,pressure,potential_u_theta,potential_dp\n";
    const double r_mid = tracer_radius + 0.75;
    for (std::size_t k = 0; k < m.theta.size(); ++k) {
      const double s = std::sin(m.theta[k]);
      // Potential flow at the ring's middle, and p - p_inf = (rho/2) V^2 (1 - 4 sin^2 theta).
      csv << m.theta[k] * 180.0 / M_PI << "," << m.count[k] << "," << m.ur[k] << "," << m.ut[k] << ","
          << m.pressure[k] << "," << -m.speed * (1.0 + tracer_radius * tracer_radius / (r_mid * r_mid)) * s << ","
          << 0.5 * rho * m.speed * m.speed * (1.0 - 4.0 * s * s) << "\n";
    }
    write_file_atomically(stem.string() + ".csv", csv.str());
  }
  nlohmann::ordered_json j;
  j["runs"] = dirs;
  j["window"] = {o.from, o.to};
  j["samples"] = total.samples;
  j["tracer_speed_mean"] = m.speed;
  j["theta0_deg"] = fit.theta0 * 180.0 / M_PI;
  j["theta0_stderr_deg"] = std::isfinite(theta0_err) ? nlohmann::ordered_json(theta0_err * 180.0 / M_PI) : nullptr;
  j["amplitude"] = fit.amplitude;
  j["amplitude_over_speed"] = fit.amplitude / m.speed;
  j["bootstrap"] = dirs.size() > 1 ? "200 resamples of the runs (seeds)"
                                   : "200 resamples of ten consecutive time blocks of the one run";
  j["method"] = "theta counter-clockwise from +x (the rear), folded onto [0, pi]; ring D/2 + d/2 < r < D/2 + d; "
                "u_theta = -A sin(theta) for theta >= theta0, linear to 0 at theta = 0 in the wake; weighted least "
                "squares with bin counts as weights, theta0 scanned on a 0.1 degree grid";
  write_file_atomically(stem.string() + ".json", j.dump(2) + "\n");
  const fs::path script = fs::path(DRAGSIM_SOURCE_DIR) / "tools" / "plot_surface.py";
  if (fs::exists("/usr/bin/python3") && fs::exists(script) &&
      run_program({"/usr/bin/python3", script.string(), stem.string() + ".csv", stem.string() + ".json",
                   stem.string() + ".png"}) != 0)
    std::fprintf(stderr, "note: no PNG (matplotlib missing?)\n");
  std::printf("surface flow over steps %ld..%ld of %zu run(s): theta0 = %.1f deg (+- %.1f), A / V = %.3f; written "
              "to %s.*\n",
              o.from, o.to, dirs.size(), fit.theta0 * 180.0 / M_PI, theta0_err * 180.0 / M_PI, fit.amplitude / m.speed,
              stem.c_str());
  return 0;
}

}  // namespace dragsim
