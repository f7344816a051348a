// The separation angle theta0 of the flow round the tracer (Takada & Hayakawa's form).
// theta is counter-clockwise from +x, the rear of a tracer moving along -x, folded onto
// [0, pi].
//
// Model: attached flow u_theta(theta) = -A sin(theta) for theta0 <= theta <= pi, and no flow
// at all, u_theta = 0, in the wake theta < theta0. A bin's datum is the mean velocity of its
// grains, so the model it is compared with is the model's average over the bin,
//   g_i(theta0) = (1 / width_i) * integral over [max(lo_i, theta0), hi_i] of sin, u_i ~ -A g_i,
// which makes theta0 continuous: one inside a bin shows as a partly attached bin (data made
// by sampling -A sin at bin centres instead fit the same theta0 when it is a bin edge, with A
// larger by the factor h / sin(h), h the half-width: 1.0013 for 5 degree bins).
// Bins are taken in increasing theta, contiguous, with edges half-way between neighbouring
// centres (the outer edges mirror the inner ones, clipped to [0, pi]); empty bins must stay
// in the list, since they fix the edges.
//
// Fit: weighted least squares, the weights being the bins' grain counts (a bin's mean of n
// grains has variance ~ 1/n). For a given theta0, A has a closed form; only the one bin that
// contains theta0 depends on it, and within that bin the best theta0 has a closed form too,
// so the global minimum is found exactly among the bin edges and one point per bin.
//
// Bins with no grains (weight 0, or a NaN velocity) carry no velocity and say nothing: the
// residual is flat while theta0 moves through them. Where several theta0 fit equally well,
// the largest is returned, i.e. the flow is taken as attached from the first bin that shows
// attached flow: with an empty cavity behind the tracer and no wake data, theta0 is the
// cavity's upper edge, and `theta0_lowest` says how far down it could be (here 0).
#pragma once
#include <cmath>
#include <cstdint>
#include <vector>

namespace dragsim {

struct SeparationFit {
  double theta0 = 0.0;         // radians
  double amplitude = 0.0;      // A
  double residual = 0.0;       // weighted sum of squared residuals
  double theta0_lowest = 0.0;  // every theta0 in [theta0_lowest, theta0] fits equally well
  double theta0_stderr = NAN;  // radians; NaN unless fit_separation_angle_bootstrap sets it
  int bins_used = 0;           // bins with grains and a finite velocity
};

// Bins with zero weight or a NaN velocity are ignored (empty cavity bins stay undefined).
// theta must be increasing and the three vectors of equal length (std::invalid_argument).
SeparationFit fit_separation_angle(const std::vector<double>& theta, const std::vector<double>& u_theta,
                                   const std::vector<double>& weight);

// The same fit, with theta0_stderr from a residual bootstrap of this one profile: for use
// where there are no independent groups (runs, time blocks) to resample instead.
SeparationFit fit_separation_angle_bootstrap(const std::vector<double>& theta, const std::vector<double>& u_theta,
                                             const std::vector<double>& weight, int replicas = 200,
                                             std::uint64_t seed = 2026);

}  // namespace dragsim
