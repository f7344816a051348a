// The separation angle theta0 of the flow round the tracer (MODEL.md "Surface flow"). theta
// is counter-clockwise from +x, the rear of a tracer moving along -x, folded onto [0, pi].
// Model: attached potential flow u_theta = -A sin(theta) for theta0 <= theta <= pi, and a
// wake for theta < theta0 in which u_theta falls linearly to 0 at the rear axis,
// u_theta = -A sin(theta0) theta / theta0 (continuous at theta0). theta0 and A are fitted
// together by weighted least squares (weights: the grain count of each bin, i.e. density):
// for each theta0 on a 0.1 degree grid, A has a closed form; the best theta0 wins. theta0 is
// never put inside the empty cavity behind the tracer (bins without grains): the scan starts
// at the lower edge of the first bin that has grains.
#pragma once
#include <vector>

namespace dragsim {

struct SeparationFit {
  double theta0 = 0.0;     // radians
  double amplitude = 0.0;  // A
  double residual = 0.0;   // weighted sum of squared residuals
};

// Bins with zero weight or a NaN velocity are ignored (empty cavity bins stay undefined).
SeparationFit fit_separation_angle(const std::vector<double>& theta, const std::vector<double>& u_theta,
                                   const std::vector<double>& weight);

}  // namespace dragsim
