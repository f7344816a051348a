// The Verlet skin chosen at each list rebuild from how fast the grains drift. A speed knob
// only: the bits never depend on the skin or on when the list is rebuilt.
//
// A step costs about c (1 + a s), since the candidate pairs that the pair loop and the gather
// walk grow with the skin s; a rebuild costs about R steps; and a list lasts (s / 2) / u
// steps when the grains drift u per step. The cost per step, c (1 + a s) + R c u / (s / 2),
// is least at s = sqrt(2 R u / a). R and a were measured on this machine's bench and reduced
// sets (tests/bench/profile.md, 2026-12-18): a rebuild costs about 15 steps, and each 0.1 d
// of skin about 6% of a step. The optimum is flat, so these need not be exact.
#pragma once
#include <cmath>

namespace dragsim {

constexpr double kRebuildCostInSteps = 15.0;
constexpr double kStepCostPerSkin = 0.6;  // fraction of a step per d of skin
constexpr double kLargestSkinFactor = 5.0;  // the skin stays within [smallest, 5 smallest]

// The skin for the next list, given the largest grain drift per step over the last one.
inline double adaptive_skin(double smallest, double drift_per_step) {
  const double best = std::sqrt(2.0 * kRebuildCostInSteps * drift_per_step / kStepCostPerSkin);
  if (!(best > smallest)) return smallest;  // also a drift of 0 or NaN
  return best < kLargestSkinFactor * smallest ? best : kLargestSkinFactor * smallest;
}

}  // namespace dragsim
