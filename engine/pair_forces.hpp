// The pair force loop: linear spring-dashpot normal force and the Cundall-Strack tangential
// spring, for a range of candidate pairs, into per-pair buffers in canonical pair order.
// Two implementations with the same IEEE operations in the same order, so their results
// are bitwise equal: a scalar loop, and an AVX2 loop that computes four pairs per
// instruction (no FMA, sqrt and division are correctly rounded in both). The AVX2 loop is
// chosen at run time where the CPU has it; tests compare the two.
#pragma once
#include <cstdint>

namespace dragsim {

enum class PairKernel : std::uint8_t { automatic, scalar, avx2 };

struct PairForceArgs {
  const double *x, *y, *vx, *vy, *omega, *radius;  // bodies
  const std::uint32_t *first, *second;              // canonical pairs
  double* spring;                                   // tangential spring xi per pair
  std::uint8_t* touching;                           // bit 0 touching, bit 1 changed
  double *fx, *fy, *ft;                             // per-pair force on `first`; f_t along t
  double kn, eta_n, kt, eta_t, mu, dt, lx, ly;
  bool periodic_y, clip;
};

// Pairs [begin, end). Friction = false never reads or writes spring and ft.
// Invariant both rely on: a pair that is apart holds +0 in spring, fx, fy and ft (set when it
// parts, and at every list rebuild). The scalar loop leaves such pairs alone; the AVX2 loop
// rewrites them with +0 when they share a vector with a touching pair.
template <bool Friction> void pair_forces_scalar(const PairForceArgs& a, long begin, long end);
template <bool Friction> void pair_forces_avx2(const PairForceArgs& a, long begin, long end);

bool cpu_has_avx2();
// automatic -> avx2 where the CPU has it, else scalar; avx2 on a CPU without it -> scalar.
PairKernel resolve_pair_kernel(PairKernel requested);
const char* pair_kernel_name(PairKernel kernel);

}  // namespace dragsim
