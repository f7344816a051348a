// One body's half-kick and drift, as the scalar body loops do them (engine/simulation.cpp,
// engine/half_kick.cpp); the AVX-512 loop (engine/kick_drift_avx512.cpp) repeats their IEEE
// operations lane by lane.
#pragma once
#include <cmath>

#include "engine/bodies.hpp"
#include "engine/kick_drift.hpp"

namespace dragsim {
// Internal linkage, as pair_sum.hpp: each file that includes this has its own copy, and one
// built for another instruction set is never linked into scalar code.
namespace {

// One half-kick of body i over h: rolling resistance exactly, then the translational kick
// with MODEL.md's plate-friction rule. Returns the plate's x-force on the body.
template <bool PlateFriction>
inline double kick_body(Bodies& b, long i, double h, double plate_dv, const KickFactors& f) {
  b.omega[i] = b.omega[i] * f.spin_decay + b.torque[i] * f.spin_gain;
  // A prescribed velocity has inv_mass 0: the kick adds exactly 0 and plate friction skips it.
  double vx = b.vx[i] + h * b.fx[i] * f.inv_mass;
  double vy = b.vy[i] + h * b.fy[i] * f.inv_mass;
  double plate_x = 0.0;
  if (PlateFriction && f.inv_mass != 0.0) {
    // Remove min(mu g h, |v_pred|) along v_pred: never reverses a velocity, and holds a
    // body at rest under small forces (static friction).
    const double speed = std::sqrt(vx * vx + vy * vy);
    const double pred_x = vx;
    if (speed <= plate_dv) {
      vx = 0.0;
      vy = 0.0;
    } else {
      const double scale = plate_dv / speed;
      vx -= scale * vx;
      vy -= scale * vy;
    }
    plate_x = f.mass * (vx - pred_x) / h;
  }
  b.vx[i] = vx;
  b.vy[i] = vy;
  return plate_x;
}

// Body i's drift over dt, wrapped into the box along x (and y when periodic_y).
inline void drift_body(Bodies& b, long i, double dt, double lx, double ly, bool periodic_y) {
  double x = b.x[i] + dt * b.vx[i];
  if (x >= lx) { x -= lx; ++b.image_x[i]; }
  else if (x < 0.0) { x += lx; --b.image_x[i]; }
  b.x[i] = x;
  double y = b.y[i] + dt * b.vy[i];
  if (periodic_y) {
    if (y >= ly) { y -= ly; ++b.image_y[i]; }
    else if (y < 0.0) { y += ly; --b.image_y[i]; }
  }
  b.y[i] = y;
}

}  // namespace
}  // namespace dragsim
