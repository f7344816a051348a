// The perfect-fluid drag with separation (MODEL.md "Perfect fluid with separation"):
// F_drag = ((3 + 2e)/2 - (2/3) sin^2 theta0) sin theta0 D rho V^2, rho = 4 phi m / (pi d^2).
#pragma once
#include <cmath>

namespace dragsim {

// The coefficient of V^2; theta0 in degrees, rho the grains' mass density per area.
inline double perfect_fluid_drag_coefficient(double e, double theta0_deg, double diameter, double rho) {
  const double s = std::sin(theta0_deg * M_PI / 180.0);
  return ((3.0 + 2.0 * e) / 2.0 - (2.0 / 3.0) * s * s) * s * diameter * rho;
}

}  // namespace dragsim
