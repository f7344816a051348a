#include "replay/separation.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "engine/rng.hpp"
#include "replay/statistics.hpp"

namespace dragsim {

namespace {

// The bins that have grains and a velocity, with their edges.
struct Data {
  std::vector<double> lo, hi, u, w;
  std::vector<std::size_t> index;  // position in the caller's vectors
};

Data used_bins(const std::vector<double>& theta, const std::vector<double>& u, const std::vector<double>& w) {
  const std::size_t n = theta.size();
  if (u.size() != n || w.size() != n) throw std::invalid_argument("fit_separation_angle: vectors of unequal length");
  for (std::size_t i = 1; i < n; ++i)
    if (!(theta[i] > theta[i - 1])) throw std::invalid_argument("fit_separation_angle: theta must increase");
  // Edges half-way between centres; the outer ones mirror their neighbour, clipped to [0, pi].
  std::vector<double> edge(n + 1);
  for (std::size_t i = 1; i < n; ++i) edge[i] = 0.5 * (theta[i - 1] + theta[i]);
  edge[0] = n > 1 ? std::max(0.0, theta[0] - (edge[1] - theta[0])) : 0.0;
  edge[n] = n > 1 ? std::min(M_PI, theta[n - 1] + (theta[n - 1] - edge[n - 1])) : M_PI;
  Data d;
  for (std::size_t i = 0; i < n; ++i)
    if (w[i] > 0.0 && std::isfinite(u[i])) {
      d.lo.push_back(edge[i]);
      d.hi.push_back(edge[i + 1]);
      d.u.push_back(u[i]);
      d.w.push_back(w[i]);
      d.index.push_back(i);
    }
  return d;
}

// The bin average of the unit model: (1 / width) * integral of sin over the attached part.
double attached_mean(double lo, double hi, double theta0) {
  if (theta0 >= hi) return 0.0;
  return (std::cos(std::max(lo, theta0)) - std::cos(hi)) / (hi - lo);
}

// The least-squares A and residual for one theta0. The residual is summed directly rather
// than as S_uu - (S_gu)^2 / S_gg, which cancels to noise for an exact profile.
SeparationFit fit_at(const Data& d, double theta0) {
  double wgg = 0.0, wgu = 0.0;
  for (std::size_t i = 0; i < d.u.size(); ++i) {
    const double g = attached_mean(d.lo[i], d.hi[i], theta0);
    wgg += d.w[i] * g * g;
    wgu += d.w[i] * g * d.u[i];
  }
  SeparationFit f;
  f.theta0 = theta0;
  f.amplitude = wgg > 0.0 ? -wgu / wgg : 0.0;
  for (std::size_t i = 0; i < d.u.size(); ++i) {
    const double r = d.u[i] + f.amplitude * attached_mean(d.lo[i], d.hi[i], theta0);
    f.residual += d.w[i] * r * r;
  }
  return f;
}

}  // namespace

SeparationFit fit_separation_angle(const std::vector<double>& theta, const std::vector<double>& u,
                                   const std::vector<double>& w) {
  const Data d = used_bins(theta, u, w);
  const std::size_t n = d.u.size();
  if (n == 0) return {NAN, NAN, NAN, NAN, NAN, 0};

  // Candidates: every edge of a used bin, and in each used bin the best interior theta0.
  // With theta0 inside bin i, the bins above are fully attached (sums a = sum w G^2,
  // b = sum w G u), those below empty, and bin i's x = g_i runs from G_i down to 0. The
  // residual is S_uu - (b + w_i u_i x)^2 / (a + w_i x^2), stationary where x = u_i a / b.
  std::vector<double> candidates;
  double a = 0.0, b = 0.0;
  for (std::size_t i = n; i-- > 0;) {
    candidates.push_back(d.hi[i]);
    candidates.push_back(d.lo[i]);
    const double full = attached_mean(d.lo[i], d.hi[i], 0.0);
    if (b != 0.0) {
      const double x = d.u[i] * a / b;
      if (x > 0.0 && x < full) candidates.push_back(std::acos(std::cos(d.hi[i]) + x * (d.hi[i] - d.lo[i])));
    }
    a += d.w[i] * full * full;
    b += d.w[i] * full * d.u[i];
  }
  // Largest first, and a later (smaller) theta0 wins only by a clear margin: where the data
  // cannot tell (theta0 moving through empty bins), the flow is attached from the first bin
  // that shows it. The margin is far below any residual change real data can make.
  std::sort(candidates.begin(), candidates.end(), std::greater<>());
  double suu = 0.0;
  for (std::size_t i = 0; i < n; ++i) suu += d.w[i] * d.u[i] * d.u[i];
  SeparationFit best = fit_at(d, candidates.front());
  for (double t0 : candidates) {
    const SeparationFit f = fit_at(d, t0);
    if (f.residual < best.residual - 1e-12 * suu) best = f;
  }
  // theta0 stays a best fit down to the upper edge of the used bin below it (0 if none),
  // unless it lies inside or at the top of a used bin: then the residual changes at once.
  best.theta0_lowest = 0.0;
  for (std::size_t i = 0; i < n; ++i)
    if (d.lo[i] < best.theta0) best.theta0_lowest = std::max(best.theta0_lowest, std::min(d.hi[i], best.theta0));
  best.bins_used = static_cast<int>(n);
  return best;
}

// A residual bootstrap. A bin's mean of w grains has variance sigma^2 / w, so the scaled
// residuals sqrt(w) (u - model) are draws from one distribution; each replica puts
// resampled ones back on the fitted model, u* = model + s* / sqrt(w), and is refitted. The
// residuals are centred and inflated by sqrt(n / (n - 2)) for the two fitted parameters
// (which otherwise make them too small). This needs no assumption on the noise's shape,
// keeps the empty bins empty, and gives zero error for an exact profile, as it should. The
// spread over replicas of theta0 is the standard error.
SeparationFit fit_separation_angle_bootstrap(const std::vector<double>& theta, const std::vector<double>& u,
                                             const std::vector<double>& w, int replicas, std::uint64_t seed) {
  SeparationFit fit = fit_separation_angle(theta, u, w);
  const Data d = used_bins(theta, u, w);
  const std::size_t n = d.u.size();
  if (n < 3 || !std::isfinite(fit.theta0)) return fit;
  std::vector<double> model(n), scaled(n);
  double mean = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    model[i] = -fit.amplitude * attached_mean(d.lo[i], d.hi[i], fit.theta0);
    scaled[i] = std::sqrt(d.w[i]) * (d.u[i] - model[i]);
    mean += scaled[i] / n;
  }
  const double inflate = std::sqrt(static_cast<double>(n) / (n - 2));
  for (double& s : scaled) s = (s - mean) * inflate;
  Rng rng(seed);
  std::vector<double> angles, u_star = u;
  for (int rep = 0; rep < replicas; ++rep) {
    for (std::size_t i = 0; i < n; ++i) u_star[d.index[i]] = model[i] + scaled[rng.below(n)] / std::sqrt(d.w[i]);
    angles.push_back(fit_separation_angle(theta, u_star, w).theta0);
  }
  fit.theta0_stderr = sample_standard_deviation(angles);
  return fit;
}

}  // namespace dragsim
