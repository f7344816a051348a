// Drag-law fits (MODEL.md "Yield force"): for each density, F = F0 + alpha V^2 fitted as
// V(F) = sqrt((F - F0) / alpha) (V is the noisy variable) over a window of V, or, for
// velocity-driven runs, directly as F(V) (F is the noisy variable); then, over the
// densities, alpha = C_a (phi_c - phi)^-beta and F0 = C_0 (phi_c - phi)^-beta' jointly with one
// shared phi_c. Levenberg-Marquardt from Eigen (unsupported/NonLinearOptimization); error bars
// from a bootstrap over the runs (seeds) of each (phi, F_ex) point.
#pragma once
#include <string>
#include <vector>

namespace dragsim {

// One run. Force-driven: F_ex exact, V and its standard error measured. Velocity-driven:
// V exact, the mean drag F and its standard error measured (force_error > 0).
struct DragPoint {
  double phi, force, speed, speed_error;
  double force_error = 0.0;
};

struct DensityFit {
  double phi = 0.0, yield_force = 0.0, alpha = 0.0;  // F0 and alpha
  int points = 0;
  bool ok = false;
};

struct CriticalFit {
  double phi_c = 0.0, beta = 0.0, beta_prime = 0.0, c_alpha = 0.0, c_yield = 0.0;
  bool ok = false;
};

// V(F) = sqrt((F - F0)/alpha) through the points with v_low <= V <= v_high, weighted by 1/err.
DensityFit fit_density(const std::vector<DragPoint>& points, double v_low, double v_high);

// Velocity-driven runs: F = F0 + alpha V^2 through the points with v_low <= V <= v_high, F the
// noisy variable, by weighted linear least squares (weights 1/err^2; closed form).
DensityFit fit_density_velocity(const std::vector<DragPoint>& points, double v_low, double v_high);

// The joint power laws over at least five densities (fewer cannot carry five parameters).
CriticalFit fit_critical(const std::vector<DensityFit>& fits);

// `dragsim fit DIR...`: reads each run's summary.json; writes OUT.json and OUT.csv. The runs
// are all force-driven or all velocity-driven (tracer.drive); a mixture is refused.
int fit_command(const std::vector<std::string>& dirs, const std::string& out, double v_low, double v_high);

}  // namespace dragsim
