#include "tools/src/separation.hpp"

#include <cmath>

namespace dragsim {

SeparationFit fit_separation_angle(const std::vector<double>& theta, const std::vector<double>& u,
                                   const std::vector<double>& w) {
  SeparationFit best;
  best.residual = INFINITY;
  // The flow has left the surface wherever there are no grains: theta0 is not inside the
  // empty cavity. The scan starts at the lower edge of the first bin with grains; without
  // this, a cavity with no data leaves every theta0 below its edge equally good.
  double theta_min = 0.0;
  for (std::size_t i = 0; i < theta.size(); ++i)
    if (w[i] > 0.0 && std::isfinite(u[i])) {
      const double half_bin = theta.size() > 1 ? 0.5 * (theta[1] - theta[0]) : 0.0;
      theta_min = std::max(0.0, theta[i] - half_bin);
      break;
    }
  const int k_first = std::max(1, static_cast<int>(std::ceil(theta_min * 1800.0 / M_PI - 1e-9)));
  for (int k = k_first; k < 1800; ++k) {  // theta0 from the cavity edge (or 0.1) to 179.9 degrees
    const double t0 = k * M_PI / 1800.0;
    // Model u = -A g(theta): g = sin(theta) attached, sin(t0) theta / t0 in the wake.
    double wgg = 0.0, wgu = 0.0;
    for (std::size_t i = 0; i < theta.size(); ++i) {
      if (!(w[i] > 0.0) || !std::isfinite(u[i])) continue;
      const double g = theta[i] >= t0 ? std::sin(theta[i]) : std::sin(t0) * theta[i] / t0;
      wgg += w[i] * g * g;
      wgu += w[i] * g * u[i];
    }
    if (!(wgg > 0.0)) continue;
    const double a = -wgu / wgg;
    double sse = 0.0;
    for (std::size_t i = 0; i < theta.size(); ++i) {
      if (!(w[i] > 0.0) || !std::isfinite(u[i])) continue;
      const double g = theta[i] >= t0 ? std::sin(theta[i]) : std::sin(t0) * theta[i] / t0;
      const double r = u[i] + a * g;
      sse += w[i] * r * r;
    }
    if (sse < best.residual) best = {t0, a, sse};
  }
  return best;
}

}  // namespace dragsim
