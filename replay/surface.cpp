// Sampling by replay, so any window of any finished run can be analysed. theta is folded
// about the x axis (theta -> 2 pi - theta with u_theta -> -u_theta); the ring's grains are
// counted with their centre, velocities taken in the tracer's frame. The bootstrap resamples
// whole runs (seeds) when there are several, else ten consecutive time blocks of the one run.
#include "replay/surface.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "engine/restitution.hpp"
#include "engine/rng.hpp"
#include "replay/separation.hpp"
#include "replay/statistics.hpp"
#include "replay/subprocess.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

constexpr double kPaperRestitution = 0.92;  // the e the paper states (MODEL.md "Damping")

struct Means { std::vector<double> theta, count, ur, ut, pressure; double speed, drag; };

Means means(const SurfaceProfile& p, double radius) {
  const int bins = static_cast<int>(p.count.size());
  const double width = M_PI / bins;
  Means m;
  m.speed = p.samples ? p.speed / p.samples : NAN;
  m.drag = p.samples ? p.drag / p.samples : NAN;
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

// The drag the normal pressure alone gives: -a \oint p cos(theta) dtheta, both halves.
double drag_from_pressure(const Means& m, double radius) {
  const double width = M_PI / static_cast<double>(m.theta.size());
  double f = 0.0;
  for (std::size_t k = 0; k < m.theta.size(); ++k) f -= 2.0 * radius * width * m.pressure[k] * std::cos(m.theta[k]);
  return f;
}

}  // namespace

void SurfaceProfile::add(const SurfaceProfile& o) {
  for (std::size_t k = 0; k < count.size(); ++k) {
    count[k] += o.count[k];
    ur[k] += o.ur[k];
    ut[k] += o.ut[k];
    force[k] += o.force[k];
  }
  samples += o.samples;
  speed += o.speed;
  drag += o.drag;
}

SurfaceObserver::SurfaceObserver(const SurfaceOptions& o, std::size_t runs)
    : o_(o), steps_{o.from, o.to, o.every}, current_(o.bins > 0 ? o.bins : 1), single_run_(runs == 1) {
  if (o.bins < 4 || o.every < 1 || o.to < o.from)
    throw InputError("surface: need --bins >= 4, --every >= 1, --to >= --from");
  // Ten time blocks of the samples the pass takes.
  const long first = steps_.next(o.from);
  const long samples = first == kNoStep ? 0 : (o.to - first) / o.every + 1;
  per_block_ = std::max(1L, samples / 10);
}

void SurfaceObserver::begin_run(const std::string& dir, const Simulation& sim, const std::string&) {
  if (!sim.has_tracer()) throw InputError(dir + " has no tracer");
  if (!runs_.empty() && sim.bodies().radius[0] != tracer_radius_)
    throw InputError(dir + " has another tracer diameter than " + runs_.front() + ": an ensemble is one scene");
  runs_.push_back(dir);
  const Bodies& b = sim.bodies();
  const double a = b.radius[0];
  double d = INFINITY;  // the small grains' diameter
  double grain_area = 0.0, e = 0.0;
  const Model& model = sim.model();
  for (std::size_t i = 1; i < b.size(); ++i) {
    d = std::min(d, 2.0 * b.radius[i]);
    grain_area += M_PI * b.radius[i] * b.radius[i];
    const double pair_mass = pair_mass_with_tracer(b.mass[i], b.mass[0], b.inv_mass[0] == 0.0);  // 0: prescribed
    e += restitution_coefficient(model.normal_stiffness, model.normal_damping, pair_mass);
  }
  tracer_radius_ = a;
  phi_sum_ += grain_area / (model.box_x * model.box_y);
  e_sum_ += e / static_cast<double>(b.size() - 1);  // grain-tracer e, weighted by number
  r_in_ = a + 0.5 * d;  // MODEL.md's ring, d the small diameter
  r_out_ = a + d;
  current_ = SurfaceProfile(o_.bins);
  in_block_ = 0;
}

void SurfaceObserver::observe(const std::string&, const Simulation& sim) {
  const Bodies& b = sim.bodies();
  const double vtx = b.vx[0], vty = b.vy[0];
  for (std::size_t i = 1; i < b.size(); ++i) {
    double x, y;
    sim.separation(static_cast<std::uint32_t>(i), 0, x, y);
    const double r = std::sqrt(x * x + y * y);
    if (r < r_in_ || r > r_out_) continue;
    double th = std::atan2(y, x);
    const double vx = b.vx[i] - vtx, vy = b.vy[i] - vty;
    double ur = (vx * x + vy * y) / r, ut = (-vx * y + vy * x) / r;
    if (th < 0.0) {  // fold: the lower half mirrors the upper one
      th = -th;
      ut = -ut;
    }
    const int k = std::min(o_.bins - 1, static_cast<int>(th / (M_PI / o_.bins)));
    current_.count[k] += 1.0;
    current_.ur[k] += ur;
    current_.ut[k] += ut;
  }
  std::vector<ChainContact> chain;
  sim.force_chain(chain);
  for (const ChainContact& c : chain) {
    if (c.first != 0) break;  // the tracer's pairs come first (it is body 0)
    double x, y;
    sim.separation(c.second, 0, x, y);
    const double th = std::fabs(std::atan2(y, x));
    const int k = std::min(o_.bins - 1, static_cast<int>(th / (M_PI / o_.bins)));
    current_.force[k] += c.normal_force;  // repulsive normal force the grain presses with
  }
  current_.samples += 1;
  current_.speed += std::sqrt(vtx * vtx + vty * vty);
  current_.drag += sim.force_balance().tracer_contact_x;
  if (single_run_ && ++in_block_ == per_block_ && groups_.size() < 9) {  // the tenth takes the rest
    groups_.push_back(current_);
    current_ = SurfaceProfile(o_.bins);
    in_block_ = 0;
  }
}

void SurfaceObserver::end_run(const std::string&) {
  if (!single_run_ || current_.samples > 0) groups_.push_back(current_);
  current_ = SurfaceProfile(o_.bins);
}

void SurfaceObserver::write(const std::string& first_dir) const {
  SurfaceProfile total(o_.bins);
  for (const SurfaceProfile& g : groups_) total.add(g);
  if (total.samples == 0) throw InputError("surface: no sample in the window");
  const Means m = means(total, tracer_radius_);
  const SeparationFit fit = fit_separation_angle(m.theta, m.ut, m.count);

  // Bootstrap: resample the groups with replacement (seeded, so the error bar repeats).
  Rng rng(2026);
  std::vector<double> angles, pressure_drags;
  for (int rep = 0; rep < 200 && groups_.size() > 1; ++rep) {
    SurfaceProfile resampled(o_.bins);
    for (std::size_t g = 0; g < groups_.size(); ++g) resampled.add(groups_[rng.below(groups_.size())]);
    const Means mr = means(resampled, tracer_radius_);
    angles.push_back(fit_separation_angle(mr.theta, mr.ut, mr.count).theta0);
    pressure_drags.push_back(drag_from_pressure(mr, tracer_radius_));
  }
  const double theta0_err = sample_standard_deviation(angles);

  const fs::path stem = o_.out.empty() ? fs::path(first_dir) / "surface" /
                                             ("surface_" + std::to_string(o_.from) + "_" + std::to_string(o_.to))
                                       : fs::path(o_.out);
  if (stem.has_parent_path()) fs::create_directories(stem.parent_path());
  const double runs = static_cast<double>(runs_.size());
  const double phi = phi_sum_ / runs, rho = 4.0 * phi / M_PI, e = e_sum_ / runs;
  const double V2 = m.speed * m.speed;
  // The perfect fluid (paper, after eq. (3)): p_inf = (1 + e) rho V^2, no free parameter.
  const double p_inf = (1.0 + e) * rho * V2, p_inf_paper = (1.0 + kPaperRestitution) * rho * V2;
  std::ostringstream csv;
  csv << std::setprecision(10)
      << "theta_deg,count,u_r,u_theta,pressure,potential_u_theta,potential_dp,potential_p,potential_p_paper_e\n";
  const double r_mid = 0.5 * (r_in_ + r_out_);
  for (std::size_t k = 0; k < m.theta.size(); ++k) {
    const double s = std::sin(m.theta[k]);
    // Potential flow at the ring's middle, and p - p_inf = (rho/2) V^2 (1 - 4 sin^2 theta).
    const double dp = 0.5 * rho * V2 * (1.0 - 4.0 * s * s);
    csv << m.theta[k] * 180.0 / M_PI << "," << m.count[k] << "," << m.ur[k] << "," << m.ut[k] << "," << m.pressure[k]
        << "," << -m.speed * (1.0 + tracer_radius_ * tracer_radius_ / (r_mid * r_mid)) * s << "," << dp << ","
        << p_inf + dp << "," << p_inf_paper + dp << "\n";
  }
  write_file_atomically(stem.string() + ".csv", csv.str());

  auto number = [](double v) { return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr); };
  const double F_pressure = drag_from_pressure(m, tracer_radius_);
  nlohmann::ordered_json j;
  j["runs"] = runs_;
  j["window"] = {o_.from, o_.to};
  j["samples"] = total.samples;
  j["tracer_speed_mean"] = m.speed;
  j["theta0_deg"] = fit.theta0 * 180.0 / M_PI;
  j["theta0_stderr_deg"] = number(theta0_err * 180.0 / M_PI);
  j["theta0_lowest_deg"] = fit.theta0_lowest * 180.0 / M_PI;  // below theta0 only empty bins: any fits
  j["amplitude"] = fit.amplitude;
  j["amplitude_over_speed"] = fit.amplitude / m.speed;
  j["bootstrap"] = single_run_ ? "200 resamples of ten consecutive time blocks of the one run"
                               : "200 resamples of the runs (seeds)";
  j["perfect_fluid_pressure"] = {
      {"formula", "p = p_inf + (rho/2) V^2 (1 - 4 sin^2 theta), p_inf = (1 + e) rho V^2, rho = 4 phi / pi"},
      {"phi", phi},
      {"rho", rho},
      {"e", e},
      {"e_source", "number-weighted grain-tracer restitution at the run's eta_n (MODEL.md)"},
      {"p_inf", p_inf},
      {"e_paper", kPaperRestitution},
      {"p_inf_paper_e", p_inf_paper}};
  j["drag"] = {{"from_normal_pressure", F_pressure},
               {"from_normal_pressure_stderr", number(sample_standard_deviation(pressure_drags))},
               {"measured_contact_force", m.drag},
               {"note", "from_normal_pressure = -a \\oint p(theta) cos(theta) dtheta over the binned normal forces; "
                        "measured_contact_force is the mean contact force on the tracer along +x over the same "
                        "samples (normal and tangential)"}};
  j["method"] = "theta counter-clockwise from +x (the rear), folded onto [0, pi]; ring D/2 + d/2 < r < D/2 + d; "
                "separation angle: the paper's form, u_theta = -A sin(theta) above theta0 and 0 below, fitted "
                "by least squares weighted by the bin counts (empty bins say nothing)";
  write_file_atomically(stem.string() + ".json", j.dump(2) + "\n");
  draw_plot("plot_surface.py", {stem.string() + ".csv", stem.string() + ".json", stem.string() + ".png"});
  std::printf("surface flow over steps %ld..%ld of %zu run(s): theta0 = %.1f deg (+- %.1f), A / V = %.3f, drag from "
              "p(theta) %.4g against %.4g measured; written to %s.*\n",
              o_.from, o_.to, runs_.size(), fit.theta0 * 180.0 / M_PI, theta0_err * 180.0 / M_PI,
              fit.amplitude / m.speed, F_pressure, m.drag, stem.c_str());
}

int surface_command(const std::vector<std::string>& dirs, const SurfaceOptions& options) {
  SurfaceObserver surface(options, dirs.size());
  replay_pass(dirs, options.from, options.to, 1, {&surface});
  surface.write(dirs.empty() ? std::string() : dirs.front());
  return 0;
}

}  // namespace dragsim
