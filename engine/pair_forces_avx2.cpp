// The AVX2 pair loop. This file alone is compiled with -mavx2 (and -mno-fma: no fused
// multiply-add, so every lane rounds exactly as pair_forces_scalar does). It uses no inline
// function from a shared header, so no AVX2 copy of one can be linked into scalar code.
#include <immintrin.h>

#include <cstring>

#include "engine/pair_forces.hpp"

namespace dragsim {

namespace {

// Four lanes from scalar loads: AMD's gather instructions are several times slower.
struct Lanes { std::uint32_t q[4]; };
inline Lanes lanes(const std::uint32_t* ids) {
  Lanes l;
  std::memcpy(l.q, ids, sizeof l.q);
  return l;
}
inline __m256d gather(const double* base, const Lanes& l) {
  return _mm256_set_pd(base[l.q[3]], base[l.q[2]], base[l.q[1]], base[l.q[0]]);
}
// d - box where d > box/2, d + box where d < -box/2: minimum_image() lane by lane.
inline __m256d minimum_image4(__m256d d, __m256d half, __m256d neg_half, __m256d box) {
  d = _mm256_blendv_pd(d, _mm256_sub_pd(d, box), _mm256_cmp_pd(d, half, _CMP_GT_OQ));
  return _mm256_blendv_pd(d, _mm256_add_pd(d, box), _mm256_cmp_pd(d, neg_half, _CMP_LT_OQ));
}

// The four touching flags of a block, as scalar code sets them: bit 0 = touching now,
// bit 1 = it changed. `now` holds one bit per lane.
inline void update_flags(std::uint8_t* flags, int now) {
  std::uint32_t w;
  std::memcpy(&w, flags, 4);
  const std::uint32_t t = (now & 1) | (now & 2) << 7 | (now & 4) << 14 | (now & 8) << 21;
  w = t | (((w & 0x01010101u) ^ t) << 1);
  std::memcpy(flags, &w, 4);
}

}  // namespace

template <bool Friction>
void pair_forces_avx2(const PairForceArgs& a, long begin, long end) {
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0);
  const __m256d sign = _mm256_set1_pd(-0.0), magnitude = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
  const __m256d box_x = _mm256_set1_pd(a.lx), half_x = _mm256_set1_pd(0.5 * a.lx), neg_half_x = _mm256_set1_pd(-(0.5 * a.lx));
  const __m256d box_y = _mm256_set1_pd(a.ly), half_y = _mm256_set1_pd(0.5 * a.ly), neg_half_y = _mm256_set1_pd(-(0.5 * a.ly));
  const __m256d kn = _mm256_set1_pd(a.kn), eta_n = _mm256_set1_pd(a.eta_n);
  const __m256d neg_kt = _mm256_set1_pd(-a.kt), kt = _mm256_set1_pd(a.kt), eta_t = _mm256_set1_pd(a.eta_t);
  const __m256d mu = _mm256_set1_pd(a.mu), dt = _mm256_set1_pd(a.dt);
  long k = begin;
  for (; k + 4 <= end; k += 4) {
    const Lanes i = lanes(a.first + k), j = lanes(a.second + k);
    const __m256d dx = minimum_image4(_mm256_sub_pd(gather(a.x, i), gather(a.x, j)), half_x, neg_half_x, box_x);
    __m256d dy = _mm256_sub_pd(gather(a.y, i), gather(a.y, j));
    if (a.periodic_y) dy = minimum_image4(dy, half_y, neg_half_y, box_y);
    const __m256d ri = gather(a.radius, i), rj = gather(a.radius, j);
    const __m256d reach = _mm256_add_pd(ri, rj);
    const __m256d r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
    const __m256d touch = _mm256_cmp_pd(r2, _mm256_mul_pd(reach, reach), _CMP_LT_OQ);
    const int now = _mm256_movemask_pd(touch);
    if (now == 0) {
      // All four apart: as in the scalar loop, only pairs that just parted are written, and
      // last step's change flags cleared. That is rare, so the scalar loop does it (its
      // arithmetic is this loop's, so it finds the same pairs apart).
      std::uint32_t was;
      std::memcpy(&was, a.touching + k, 4);
      if (was != 0) {
        pair_forces_scalar<Friction>(a, k, k + 4);
      } else if (a.zero_apart) {
        _mm256_storeu_pd(a.fxy + 2 * k, _mm256_setzero_pd());
        _mm256_storeu_pd(a.fxy + 2 * k + 4, _mm256_setzero_pd());
        if (Friction) _mm256_storeu_pd(a.ft + k, _mm256_setzero_pd());
      }
      continue;
    }
    // Lanes that are apart compute garbage and are masked to +0 at the end, which is what
    // the scalar loop leaves in their buffers.
    const __m256d r = _mm256_sqrt_pd(r2);
    const __m256d has_normal = _mm256_cmp_pd(r, zero, _CMP_GT_OQ);
    const __m256d nx = _mm256_blendv_pd(one, _mm256_div_pd(dx, r), has_normal);
    const __m256d ny = _mm256_blendv_pd(zero, _mm256_div_pd(dy, r), has_normal);
    const __m256d overlap = _mm256_sub_pd(reach, r);
    const __m256d dvx = _mm256_sub_pd(gather(a.vx, i), gather(a.vx, j));
    const __m256d dvy = _mm256_sub_pd(gather(a.vy, i), gather(a.vy, j));
    __m256d fn = _mm256_sub_pd(_mm256_mul_pd(kn, overlap),
                               _mm256_mul_pd(eta_n, _mm256_add_pd(_mm256_mul_pd(dvx, nx), _mm256_mul_pd(dvy, ny))));
    if (a.clip) fn = _mm256_blendv_pd(fn, zero, _mm256_cmp_pd(fn, zero, _CMP_LT_OQ));
    __m256d fx = _mm256_mul_pd(fn, nx), fy = _mm256_mul_pd(fn, ny);
    if (Friction) {
      const __m256d tx = _mm256_xor_pd(ny, sign), ty = nx;
      const __m256d spin = _mm256_add_pd(_mm256_mul_pd(ri, gather(a.omega, i)), _mm256_mul_pd(rj, gather(a.omega, j)));
      const __m256d slip = _mm256_sub_pd(_mm256_add_pd(_mm256_mul_pd(dvx, tx), _mm256_mul_pd(dvy, ty)), spin);
      __m256d xi = _mm256_add_pd(_mm256_loadu_pd(a.spring + k), _mm256_mul_pd(slip, dt));
      __m256d ft = _mm256_sub_pd(_mm256_mul_pd(neg_kt, xi), _mm256_mul_pd(eta_t, slip));
      const __m256d limit = _mm256_mul_pd(mu, _mm256_and_pd(fn, magnitude));
      const __m256d sliding = _mm256_cmp_pd(_mm256_and_pd(ft, magnitude), limit, _CMP_GT_OQ);
      const __m256d coulomb = _mm256_blendv_pd(_mm256_xor_pd(limit, sign), limit, _mm256_cmp_pd(ft, zero, _CMP_GT_OQ));
      const __m256d rescaled = _mm256_div_pd(_mm256_xor_pd(_mm256_add_pd(coulomb, _mm256_mul_pd(eta_t, slip)), sign), kt);
      ft = _mm256_and_pd(_mm256_blendv_pd(ft, coulomb, sliding), touch);
      xi = _mm256_and_pd(_mm256_blendv_pd(xi, rescaled, sliding), touch);
      _mm256_storeu_pd(a.spring + k, xi);
      _mm256_storeu_pd(a.ft + k, ft);
      fx = _mm256_add_pd(fx, _mm256_mul_pd(ft, tx));
      fy = _mm256_add_pd(fy, _mm256_mul_pd(ft, ty));
    }
    {  // x and y side by side: (x0 y0 x2 y2) and (x1 y1 x3 y3), then their halves
      const __m256d x = _mm256_and_pd(fx, touch), y = _mm256_and_pd(fy, touch);
      const __m256d lo = _mm256_unpacklo_pd(x, y), hi = _mm256_unpackhi_pd(x, y);
      _mm256_storeu_pd(a.fxy + 2 * k, _mm256_permute2f128_pd(lo, hi, 0x20));
      _mm256_storeu_pd(a.fxy + 2 * k + 4, _mm256_permute2f128_pd(lo, hi, 0x31));
    }
    update_flags(a.touching + k, now);
  }
  pair_forces_scalar<Friction>(a, k, end);
}

template void pair_forces_avx2<true>(const PairForceArgs&, long, long);
template void pair_forces_avx2<false>(const PairForceArgs&, long, long);

}  // namespace dragsim
