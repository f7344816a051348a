// The kick-drift body loop (kick, kick, drift) on eight bodies per instruction. The
// vector loop performs kick_body's and the drift's IEEE operations lane by lane in the same
// order, so its bits are the scalar loop's (engine/kick_body.hpp); a test compares the two
// step by step. Chosen with the AVX-512 pair loop (PairKernel::avx512); the AVX2 kernel
// keeps the scalar body loops.
#pragma once
#include <cstdint>

namespace dragsim {

// The half-kick's constants of a body: v += h f inv_mass; rolling resistance over h
// exactly, omega <- omega spin_decay + torque spin_gain; mass for the plate's force.
struct KickFactors {
  double inv_mass, mass, spin_decay, spin_gain;
};

struct KickDriftArgs {
  double *x, *y, *vx, *vy, *omega;
  const double *fx, *fy, *torque;
  std::int32_t *image_x, *image_y;
  const std::uint32_t* kick_class;  // each body's index into factors
  const KickFactors* factors;       // `classes` of them, at most kMaxVectorKickClasses
  int classes;
  double h, dt, lx, ly, plate_dv;   // plate_dv = mu g h
  bool periodic_y;
  // false where omega and torque stay +0 (Simulation::spins_are_zero_for_good): the loop
  // then neither loads nor stores them, and the kick's +0 * factors + +0 * factors is +0.
  bool spins = true;
  long bodies = 0;  // the length of kick_class: its prefetch stays below it (0: none)
  // Only for sampled_kick_drift_avx512: body i's m vx, m vy and plate x-force after the
  // pending kick go to [i - sample_from] (plate_fx only with plate friction).
  double *momentum_x = nullptr, *momentum_y = nullptr, *plate_fx = nullptr;
  long sample_from = 0;
};

// The vector loop looks the factors up in registers: scenes with more distinct bodies (a
// polydisperse packing) take the scalar loop.
constexpr int kMaxVectorKickClasses = 8;

// Bodies [begin, end), whole groups of eight (the caller's scalar loop takes the rest; a
// range of another length throws std::invalid_argument): a pending second half-kick first
// when FinishPendingKick, the first half-kick, the drift with periodic wrapping. Returns the
// largest v^2 over the bodies from first_grain on (0 if none); max is exact in any order.
template <bool PlateFriction, bool FinishPendingKick>
double kick_drift_avx512(const KickDriftArgs& a, long begin, long end, long first_grain);

// A sampled step's pass: as kick_drift_avx512<PlateFriction, true> (the same bits), and
// between the two kicks, where the step's sample sees the bodies, each body's momentum
// (m vx, m vy: kick_body's velocity times KickFactors::mass, the products of
// Simulation::half_kick's sums) and plate x-force (m (v - v_predicted) / h, +0 for a body
// that does not move, as kick_body returns it) into a's sample arrays.
template <bool PlateFriction>
double sampled_kick_drift_avx512(const KickDriftArgs& a, long begin, long end, long first_grain);

}  // namespace dragsim
