// The pair force loop: linear spring-dashpot normal force and the Cundall-Strack tangential
// spring, for a range of candidate pairs, into per-pair buffers in canonical pair order.
// Three implementations with the same IEEE operations in the same order, so their results
// are bitwise equal: a scalar loop, an AVX2 loop that computes four pairs per instruction
// and an AVX-512 loop that computes eight (no FMA; sqrt and division are correctly rounded
// in all). The widest loop the CPU has is chosen at run time; tests compare them.
#pragma once
#include <cstdint>

namespace dragsim {

enum class PairKernel : std::uint8_t { automatic, scalar, avx2, avx512 };

struct PairForceArgs {
  const double *x, *y, *vx, *vy, *omega, *radius;  // bodies
  const std::uint32_t *first, *second;              // canonical pairs
  double* spring;                                   // tangential spring xi per pair
  std::uint8_t* touching;                           // bit 0 touching, bit 1 changed
  // Per-pair force on `first`: x and y side by side (fxy[2k], fxy[2k + 1]), so that the
  // gather reads both from one line; f_t along t.
  double *fxy, *ft;
  // The gather's incidence list (ContactList::incident: two entries per pair, so entry 2k
  // is in it for every pair k), only asked for ahead: entry 2k lies among the entries of the
  // bodies near pair k's first body (the entries below a body are the pairs with a first
  // body below it plus those with a second body below it), so the pair loop brings in the
  // lines that its chunk's gather reads next.
  const std::uint32_t* incident;
  double kn, eta_n, kt, eta_t, mu, dt, lx, ly;
  bool periodic_y, clip;
  long bodies;  // loads stay below this body (a vector loop may load eight in a row, and prefetch)
  // Whether the AVX-512 loop asks for the pair arrays and the incidence list ahead: only
  // where they come from DRAM (kPrefetchPairsFrom bodies and more), since in cache the
  // prefetches only cost.
  bool prefetch_pairs = false;
  // Whether fxy and ft are slots that other pairs use too (Simulation's pair ring): then
  // every pair apart writes its +0 at every step, instead of only as it parts.
  bool zero_apart = false;
};

// From about this many bodies the step's arrays (some 250 B per body) outgrow this machine's
// last-level cache: 61k grains cost what 15k do, 243k 6% more (tests/bench/profile.md).
constexpr long kPrefetchPairsFrom = 131072;
// From this many bodies one thread keeps its pair forces in a ring of slots that stays in
// cache (Simulation's pair ring): there the forces' trips to DRAM cost more than the ring's
// extra work (tests/bench/profile.md, 2026-12-25, sixth session).
constexpr long kPairRingFrom = 131072;

// Pairs [begin, end). Friction = false never reads or writes spring and ft.
// Invariant both rely on: a pair that is apart holds +0 in spring, fxy and ft (set when it
// parts, and at every list rebuild). The scalar loop leaves such pairs alone; the vector
// loops rewrite them with +0 when they share a vector with a touching pair. With
// zero_apart, every loop writes the +0 of fxy and ft for every pair apart.
template <bool Friction> void pair_forces_scalar(const PairForceArgs& a, long begin, long end);
template <bool Friction> void pair_forces_avx2(const PairForceArgs& a, long begin, long end);
template <bool Friction> void pair_forces_avx512(const PairForceArgs& a, long begin, long end);

bool cpu_has_avx2();
bool cpu_has_avx512();  // AVX-512 F and DQ, BMI2 (the loop's flag update) and AVX2
// automatic -> the widest loop the CPU has; a loop the CPU lacks -> the widest it has
// below it (avx512 -> avx2 -> scalar).
PairKernel resolve_pair_kernel(PairKernel requested);
// "scalar", "avx2", "avx512" (as pair_kernel_name writes them); anything else throws
// std::invalid_argument naming the accepted values.
PairKernel parse_pair_kernel(const char* name);
const char* pair_kernel_name(PairKernel kernel);

}  // namespace dragsim
