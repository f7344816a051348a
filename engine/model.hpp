// The physical model of MODEL.md as plain numbers, resolved from a scenario. Reduced
// units throughout: small-grain mass m = 1, small-grain diameter d = 1, k_n = 1, so the
// time unit is tau = sqrt(m/k_n) and the force unit is k_n d. Nothing here reads files.
#pragma once
#include <cstdint>

namespace dragsim {

enum class YBoundary : std::uint8_t { walls, periodic };
enum class TracerRotation : std::uint8_t { damped, free, fixed };
enum class TracerDrive : std::uint8_t { force, velocity };

struct Model {
  // Box: periodic in x; flat immovable walls at y = 0 and y = box_y, or periodic y.
  double box_x = 210.0;
  double box_y = 105.0;
  YBoundary y_boundary = YBoundary::walls;

  // Contacts (linear spring-dashpot, Cundall-Strack tangential spring).
  double normal_stiffness = 1.0;       // k_n
  double normal_damping = 0.75;        // eta_n (sqrt(m k_n))
  double tangential_stiffness = 2.0 / 7.0;  // k_t
  double tangential_damping = 0.75 * 2.0 / 7.0;  // eta_t
  double grain_friction = 0.2;         // mu_s between bodies; 0 = frictionless grains
  double wall_friction = 0.2;          // mu_s at the walls
  bool clip_normal_force = false;      // clip f^n at zero (no dashpot pull); off = the paper
  double rolling_resistance = 447.0;   // zeta_w, torque per angular velocity

  // Bottom plate: Coulomb dry friction -mu m g v/|v| on every body.
  double plate_friction = 0.0;         // mu
  double gravity = 0.002;              // g = k_n d / (500 m)

  // Tracer (body 0 when present).
  TracerDrive tracer_drive = TracerDrive::force;
  double tracer_force = 0.2;           // F_ex; acts along -x
  double tracer_velocity = 0.0;        // V for drive = velocity; along -x
  TracerRotation tracer_rotation = TracerRotation::damped;

  // Integration and neighbour search.
  double dt = 0.002;
  // Verlet skin; a pure speed knob, never changes results. With adaptive_skin, the first
  // list's skin and the smallest one (engine/adaptive_skin.hpp).
  double skin = 0.05;
  bool adaptive_skin = true;

  bool frictional_grains() const { return grain_friction > 0.0; }
  bool has_plate_friction() const { return plate_friction > 0.0; }
  bool has_walls() const { return y_boundary == YBoundary::walls; }
};

}  // namespace dragsim
