// Body i's sum of its pair forces, in the one order the engine uses: its incidence
// entries by ascending partner id (contact_list.hpp). The gather (simulation.cpp) and
// wall_contacts (observables.cpp) both take it, so the walls' part of a body's force is
// told apart exactly.
#pragma once
#include <cstdint>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace dragsim {
// Internal linkage, as when these lived in simulation.cpp: each file that includes this has
// its own copy (so kPairSign stays a lea in the gather's loop, not a load through the GOT),
// and one built for another instruction set is never linked into scalar code.
namespace {

// x + (-1 f) is exactly x - f: the pair's second body feels -f (Newton's third law).
constexpr double kPairSign[2] = {1.0, -1.0};

// Body i's pair forces summed by ascending partner id (its incidence order), with f_t's sum
// when Friction: the gather's sums, which wall_contacts takes again to tell the walls' part.
struct PairSum {
  double fx = 0.0, fy = 0.0, ft = 0.0;
};
template <bool Friction>
[[gnu::always_inline]] inline PairSum sum_pair_forces(const std::uint32_t* offsets, const std::uint32_t* incident,
                                                      const double* pair_fxy, const double* pair_ft, long i) {
  PairSum s;
#if defined(__SSE2__)
  // x and y in the two lanes of one SSE2 register: each lane's product and sum are the
  // scalar ones below, and one load and one multiply serve both (GCC does not pair them).
  __m128d f = _mm_setzero_pd();
  for (std::uint32_t e = offsets[i]; e < offsets[i + 1]; ++e) {
    const std::uint32_t k = incident[e] >> 1;
    // The pair's second body feels -f (Newton's third law); x + (-f) is exactly x - f.
    const __m128d sign = _mm_load1_pd(&kPairSign[incident[e] & 1u]);
    f = _mm_add_pd(f, _mm_mul_pd(sign, _mm_loadu_pd(pair_fxy + 2 * k)));
    if (Friction) s.ft += pair_ft[k];  // both bodies feel torque -R f_t
  }
  s.fx = _mm_cvtsd_f64(f);
  s.fy = _mm_cvtsd_f64(_mm_unpackhi_pd(f, f));
#else
  for (std::uint32_t e = offsets[i]; e < offsets[i + 1]; ++e) {
    const std::uint32_t k = incident[e] >> 1;
    const double sign = kPairSign[incident[e] & 1u];
    s.fx += sign * pair_fxy[2 * k];
    s.fy += sign * pair_fxy[2 * k + 1];
    if (Friction) s.ft += pair_ft[k];
  }
#endif
  return s;
}

}  // namespace
}  // namespace dragsim
