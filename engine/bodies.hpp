// Struct-of-arrays state of all bodies, indexed by particle id. Body 0 is the tracer when
// the scene has one. Everything the next step reads is here or in the contact springs:
// positions, velocities, angular velocities and the forces of the last evaluation (the
// first half-kick of velocity Verlet uses them).
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "engine/page_array.hpp"

namespace dragsim {

struct Bodies {
  // Dynamic state (hashed into the state digest, saved in checkpoints).
  PageArray<double> x, y;          // position, wrapped into the box
  PageArray<std::int32_t> image_x, image_y;  // periodic images crossed (unwrapped = x + image_x lx)
  PageArray<double> vx, vy;        // velocity
  PageArray<double> omega;         // angular velocity (counter-clockwise)
  PageArray<double> fx, fy;        // force of the last evaluation (contacts + external)
  PageArray<double> torque;        // contact torque of the last evaluation
  // Constant properties.
  PageArray<double> radius;
  PageArray<double> mass;
  PageArray<double> inv_mass;      // 0 for a body whose velocity is prescribed
  PageArray<double> inertia;       // I = m d^2 / 8 (a uniform disk)

  std::size_t size() const { return x.size(); }

  // Drops the slack that add()'s push_back growth leaves (up to half of each array).
  void shrink_to_fit() {
    for (auto* v : {&x, &y, &vx, &vy, &omega, &fx, &fy, &torque, &radius, &mass, &inv_mass, &inertia})
      v->shrink_to_fit();
    image_x.shrink_to_fit();
    image_y.shrink_to_fit();
  }

  void add(double px, double py, double diameter, double body_mass) {
    x.push_back(px);
    y.push_back(py);
    image_x.push_back(0);
    image_y.push_back(0);
    vx.push_back(0.0);
    vy.push_back(0.0);
    omega.push_back(0.0);
    fx.push_back(0.0);
    fy.push_back(0.0);
    torque.push_back(0.0);
    radius.push_back(0.5 * diameter);
    mass.push_back(body_mass);
    inv_mass.push_back(1.0 / body_mass);
    inertia.push_back(body_mass * diameter * diameter / 8.0);
  }
};

}  // namespace dragsim
