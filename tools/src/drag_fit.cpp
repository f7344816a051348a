#include "tools/src/drag_fit.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <unsupported/Eigen/NonLinearOptimization>
#include <unsupported/Eigen/NumericalDiff>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/run_directory.hpp"
#include "engine/rng.hpp"
#include "replay/statistics.hpp"
#include "tools/src/initial_state.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

// Eigen's functor shape: residuals(params) with a fixed number of each.
struct Residuals {
  using Scalar = double;
  enum { InputsAtCompileTime = Eigen::Dynamic, ValuesAtCompileTime = Eigen::Dynamic };
  using InputType = Eigen::VectorXd;
  using ValueType = Eigen::VectorXd;
  using JacobianType = Eigen::MatrixXd;
  int n_inputs, n_values;
  std::function<void(const Eigen::VectorXd&, Eigen::VectorXd&)> f;
  int inputs() const { return n_inputs; }
  int values() const { return n_values; }
  int operator()(const Eigen::VectorXd& x, Eigen::VectorXd& r) const {
    f(x, r);
    return 0;
  }
};

bool minimize(Residuals residuals, Eigen::VectorXd& x) {
  Eigen::NumericalDiff<Residuals> diff(residuals);
  Eigen::LevenbergMarquardt<Eigen::NumericalDiff<Residuals>, double> lm(diff);
  lm.parameters.xtol = 1e-14;
  lm.parameters.ftol = 1e-14;
  lm.parameters.maxfev = 20000;
  const int info = lm.minimize(x);
  return info >= 1 && info <= 4 && x.allFinite();
}

// The runs of one density in the speed window whose noisy variable has an error (V's for
// force-driven runs, F's for velocity-driven ones); `fit` gets their count and phi.
std::vector<DragPoint> in_window(const std::vector<DragPoint>& all, double v_low, double v_high, bool f_noisy,
                                 DensityFit& fit) {
  std::vector<DragPoint> p;
  for (const DragPoint& d : all)
    if (d.speed >= v_low && d.speed <= v_high && (f_noisy ? d.force_error : d.speed_error) > 0.0) p.push_back(d);
  fit.points = static_cast<int>(p.size());
  if (!p.empty()) fit.phi = p[0].phi;
  return p;
}

// Weighted least squares of F = F0 + alpha V^2: the normal equations of a line in V^2.
// False when all points share one speed (no slope).
bool line_in_v2(const std::vector<DragPoint>& p, const std::function<double(const DragPoint&)>& weight,
                double& f0, double& alpha) {
  double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const DragPoint& d : p) {
    const double w = weight(d), x = d.speed * d.speed;
    sw += w;
    sx += w * x;
    sy += w * d.force;
    sxx += w * x * x;
    sxy += w * x * d.force;
  }
  const double det = sw * sxx - sx * sx;
  alpha = (sw * sxy - sx * sy) / det;
  f0 = (sy - alpha * sx) / sw;
  return det > 0.0;
}

}  // namespace

DensityFit fit_density(const std::vector<DragPoint>& all, double v_low, double v_high) {
  DensityFit fit;
  const std::vector<DragPoint> p = in_window(all, v_low, v_high, false, fit);
  if (p.size() < 3) return fit;
  // Start from the straight line F = F0 + alpha V^2 (ordinary least squares).
  double f0 = 0.0, alpha0 = 0.0;
  line_in_v2(p, [](const DragPoint&) { return 1.0; }, f0, alpha0);
  Eigen::VectorXd x(2);
  x << f0, std::max(alpha0, 1e-6);
  Residuals r{2, static_cast<int>(p.size()), [&](const Eigen::VectorXd& q, Eigen::VectorXd& out) {
                for (std::size_t i = 0; i < p.size(); ++i) {
                  const double excess = std::max(p[i].force - q[0], 0.0);
                  out[i] = (p[i].speed - std::sqrt(excess / q[1])) / p[i].speed_error;
                }
              }};
  fit.ok = minimize(r, x) && x[1] > 0.0;
  fit.yield_force = x[0];
  fit.alpha = x[1];
  return fit;
}

DensityFit fit_density_velocity(const std::vector<DragPoint>& all, double v_low, double v_high) {
  DensityFit fit;
  const std::vector<DragPoint> p = in_window(all, v_low, v_high, true, fit);
  if (p.size() < 3) return fit;
  double f0 = 0.0, alpha = 0.0;
  const auto weight = [](const DragPoint& d) { return 1.0 / (d.force_error * d.force_error); };
  if (!line_in_v2(p, weight, f0, alpha)) return fit;  // one speed only: no slope
  fit.alpha = alpha;
  fit.yield_force = f0;
  fit.ok = std::isfinite(fit.alpha) && fit.alpha > 0.0;
  return fit;
}

CriticalFit fit_critical(const std::vector<DensityFit>& fits) {
  CriticalFit c;
  std::vector<DensityFit> f;
  for (const DensityFit& d : fits)
    if (d.ok && d.alpha > 0.0 && d.yield_force > 0.0) f.push_back(d);
  if (f.size() < 5) return c;
  double phi_max = 0.0;
  for (const DensityFit& d : f) phi_max = std::max(phi_max, d.phi);
  // Parameters: log C_a, beta, log C_0, beta', and u with phi_c = phi_max + exp(u) > phi_max.
  Eigen::VectorXd x(5);
  x << std::log(f.back().alpha), 0.3, std::log(f.back().yield_force), 0.3, std::log(0.01);
  Residuals r{5, static_cast<int>(2 * f.size()), [&](const Eigen::VectorXd& q, Eigen::VectorXd& out) {
                const double phi_c = phi_max + std::exp(q[4]);
                for (std::size_t i = 0; i < f.size(); ++i) {
                  const double gap = std::log(phi_c - f[i].phi);
                  out[2 * i] = std::log(f[i].alpha) - (q[0] - q[1] * gap);
                  out[2 * i + 1] = std::log(f[i].yield_force) - (q[2] - q[3] * gap);
                }
              }};
  c.ok = minimize(r, x);
  c.c_alpha = std::exp(x[0]);
  c.beta = x[1];
  c.c_yield = std::exp(x[2]);
  c.beta_prime = x[3];
  c.phi_c = phi_max + std::exp(x[4]);
  return c;
}

int fit_command(const std::vector<std::string>& dirs, const std::string& out, double v_low, double v_high) {
  std::map<long, std::vector<DragPoint>> by_phi;  // phi in 1e-4 steps
  int by_force = 0, by_velocity = 0;
  for (const std::string& dir : dirs) {
    std::ifstream in(fs::path(dir) / "summary.json");
    if (!in) throw InputError(dir + " has no summary.json");
    try {
      const nlohmann::json s = nlohmann::json::parse(in);
      const auto& t = s.at("tracer");
      if (t.value("drive", std::string("force")) == "velocity") {
        ++by_velocity;
        // V is the prescribed one; the drag is measured, with its block error.
        if (!t.at("F_drag_mean").is_number() || !t.at("F_drag_stderr").is_number()) continue;
        by_phi[std::lround(s.at("phi").get<double>() * 1e4)].push_back(
            {s.at("phi").get<double>(), t.at("F_drag_mean").get<double>(), t.at("V_drive").get<double>(), 0.0,
             t.at("F_drag_stderr").get<double>()});
        continue;
      }
      ++by_force;
      if (!t.at("V_mean").is_number() || !t.at("V_stderr").is_number()) continue;
      // Stuck and stick-slip runs have no steady speed: they stay out of the fits.
      if (t.contains("motion") && t.at("motion") != "flowing") {
        std::fprintf(stderr, "fit: %s is %s, left out\n", dir.c_str(), t.at("motion").get<std::string>().c_str());
        continue;
      }
      const DragPoint d{s.at("phi").get<double>(), t.at("F_ex").get<double>(), t.at("V_mean").get<double>(),
                        t.at("V_stderr").get<double>()};
      by_phi[std::lround(d.phi * 1e4)].push_back(d);
    } catch (const std::exception& e) {
      throw InputError(dir + "/summary.json: " + e.what());
    }
  }
  if (by_force > 0 && by_velocity > 0)
    throw InputError("fit: " + std::to_string(by_force) + " force-driven and " + std::to_string(by_velocity) +
                     " velocity-driven runs given: their noisy variables differ, so fit them apart");
  const bool velocity = by_velocity > 0;
  const auto fit_one = [&](const std::vector<DragPoint>& points) {
    return velocity ? fit_density_velocity(points, v_low, v_high) : fit_density(points, v_low, v_high);
  };
  // Bootstrap: resample the runs of each density with replacement, refit everything.
  std::vector<DensityFit> fits;
  for (auto& [key, points] : by_phi) fits.push_back(fit_one(points));
  const CriticalFit critical = fit_critical(fits);
  Rng rng(20261212);
  std::vector<std::vector<double>> boot_f0(fits.size()), boot_alpha(fits.size());
  std::vector<double> boot_phic, boot_beta, boot_betap;
  for (int rep = 0; rep < 200; ++rep) {
    std::vector<DensityFit> bf;
    std::size_t k = 0;
    for (auto& [key, points] : by_phi) {
      std::vector<DragPoint> sample;
      for (std::size_t i = 0; i < points.size(); ++i) sample.push_back(points[rng.below(points.size())]);
      bf.push_back(fit_one(sample));
      if (bf.back().ok) {
        boot_f0[k].push_back(bf.back().yield_force);
        boot_alpha[k].push_back(bf.back().alpha);
      }
      ++k;
    }
    const CriticalFit bc = fit_critical(bf);
    if (bc.ok) {
      boot_phic.push_back(bc.phi_c);
      boot_beta.push_back(bc.beta);
      boot_betap.push_back(bc.beta_prime);
    }
  }
  auto num = [](double v) { return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr); };
  nlohmann::ordered_json j;
  j["window"] = {{"V_low", v_low}, {"V_high", v_high}};
  j["drive"] = velocity ? "velocity" : "force";
  j["model"] = velocity ? "F = F0 + alpha V^2 per density from velocity-driven runs (F the noisy variable, V exact), "
                          "weighted linear least squares"
                        : "V(F) = sqrt((F - F0) / alpha) per density (V the noisy variable), Levenberg-Marquardt (Eigen)";
  std::ostringstream csv;
  csv << std::setprecision(10) << "phi,points,F0,F0_err,alpha,alpha_err,ok\n";
  for (std::size_t k = 0; k < fits.size(); ++k) {
    const double f0_err = sample_standard_deviation(boot_f0[k]), alpha_err = sample_standard_deviation(boot_alpha[k]);
    j["densities"].push_back({{"phi", fits[k].phi}, {"points", fits[k].points}, {"F0", num(fits[k].yield_force)},
                              {"F0_err", num(f0_err)}, {"alpha", num(fits[k].alpha)},
                              {"alpha_err", num(alpha_err)}, {"ok", fits[k].ok}});
    csv << fits[k].phi << "," << fits[k].points << "," << fits[k].yield_force << "," << f0_err << ","
        << fits[k].alpha << "," << alpha_err << "," << fits[k].ok << "\n";
  }
  const auto sd = [&](const std::vector<double>& v) { return num(sample_standard_deviation(v)); };
  if (critical.ok)
    j["critical"] = {{"phi_c", critical.phi_c}, {"phi_c_err", sd(boot_phic)}, {"beta", critical.beta},
                     {"beta_err", sd(boot_beta)}, {"beta_prime", critical.beta_prime},
                     {"beta_prime_err", sd(boot_betap)}, {"C_alpha", critical.c_alpha},
                     {"C_F0", critical.c_yield},
                     {"model", "alpha = C_alpha (phi_c - phi)^-beta, F0 = C_F0 (phi_c - phi)^-beta', joint, one phi_c"}};
  else
    j["critical"] = "not fitted: it needs at least five densities with a positive F0 and alpha";
  write_file_atomically(out + ".json", j.dump(2) + "\n");
  write_file_atomically(out + ".csv", csv.str());
  std::printf("fitted %zu densities from %zu runs%s; written to %s.json and .csv\n", fits.size(), dirs.size(),
              critical.ok ? (", phi_c = " + std::to_string(critical.phi_c)).c_str() : "", out.c_str());
  return 0;
}

}  // namespace dragsim
