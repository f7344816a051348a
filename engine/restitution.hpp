// Closed forms of the linear spring-dashpot collision (MODEL.md "Damping"): for a pair of
// reduced mass m_eff, stiffness k and dashpot eta, b = eta / (2 m_eff), w = sqrt(k/m_eff - b^2),
// the restitution is e = exp(-pi b / w) and the contact lasts pi / w. Used for reporting and
// to turn a requested restitution into eta_n; never on the state path.
#pragma once
#include <cmath>

namespace dragsim {

inline double reduced_mass(double m1, double m2) { return m1 * m2 / (m1 + m2); }

// A grain's pair mass against the tracer: a velocity-driven (prescribed) tracer moves as if
// of infinite mass, so the pair's mass is the grain's.
inline double pair_mass_with_tracer(double grain_mass, double tracer_mass, bool prescribed) {
  return prescribed ? grain_mass : reduced_mass(grain_mass, tracer_mass);
}

// e = 0 when the pair is overdamped (it never rebounds).
inline double restitution_coefficient(double stiffness, double damping, double pair_mass) {
  const double b = damping / (2.0 * pair_mass);
  const double w2 = stiffness / pair_mass - b * b;
  if (w2 <= 0.0) return 0.0;
  return std::exp(-M_PI * b / std::sqrt(w2));
}

inline double contact_duration(double stiffness, double damping, double pair_mass) {
  const double b = damping / (2.0 * pair_mass);
  const double w2 = stiffness / pair_mass - b * b;
  return w2 > 0.0 ? M_PI / std::sqrt(w2) : INFINITY;
}

// The dashpot eta that gives restitution e (0 < e < 1) for the pair: inverts e(eta).
inline double damping_for_restitution(double stiffness, double e, double pair_mass) {
  const double log_e = std::log(e);
  return -2.0 * log_e * std::sqrt(stiffness * pair_mass / (M_PI * M_PI + log_e * log_e));
}

}  // namespace dragsim
