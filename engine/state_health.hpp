#pragma once
// What a run checks of the state every 100 steps (tools/src/run_driver.cpp): whether it
// has blown up. Simulation::health() scans it with the thread team, each thread its own
// shares, while a serial scan would keep the other threads waiting.
#include <cstdint>
#include <limits>

namespace dragsim {

struct StateHealth {
  static constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  // The lowest id whose x + y + vx + vy + omega is not finite (a NaN, an infinity, or a sum
  // that overflows), or kNone.
  std::uint32_t non_finite_body = kNone;
  // The largest speed |v|, and the lowest id that has it (only when all are finite).
  double fastest_speed = 0.0;
  std::uint32_t fastest_body = 0;
  // Whether largest_overlap() exceeds the limit asked for; only when it does, that overlap
  // and its body (as largest_overlap() gives them), 0 otherwise.
  bool overlap_exceeded = false;
  double largest_overlap = 0.0;
  std::uint32_t overlap_body = 0;
};

// Whether a pair of radii summing to r_sum, |d|^2 = d2 apart, may overlap by more than
// limit > 0: r_sum - |d| > limit needs |d|^2 < (r_sum - limit)^2 with r_sum > limit. The
// bound is raised by 1e-9 (the round-off of either side is about 1e-16 of it), so a pair
// whose r_sum - sqrt(d2) exceeds the limit is never missed, and no square root is taken.
inline bool overlap_may_exceed(double r_sum, double d2, double limit) {
  const double reach = r_sum - limit;
  return reach > 0.0 && d2 < reach * reach * (1.0 + 1e-9);
}

}  // namespace dragsim
