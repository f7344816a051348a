// The AVX-512 pair loop: eight pairs per instruction, with mask registers where the AVX2
// loop blends. This file alone is compiled with -mavx512f -mavx512dq, and -ffp-contract=off:
// no fused multiply-add, so every lane rounds exactly as pair_forces_scalar does (-mno-fma
// cannot do that with AVX-512; CMakeLists.txt). It uses no inline function from a shared
// header, so no AVX-512 copy of one can be linked into scalar code.
#include <immintrin.h>

#include <cstring>

#include "engine/pair_forces.hpp"

namespace dragsim {

namespace {

// Eight lanes from scalar loads: vgatherdpd was 20-30% slower here (profile.md).
inline __m512d gather(const double* base, const std::uint32_t* q) {
  return _mm512_set_pd(base[q[7]], base[q[6]], base[q[5]], base[q[4]], base[q[3]], base[q[2]], base[q[1]], base[q[0]]);
}
// The eight first bodies of a block of pairs. Pairs are sorted by their first body, which
// therefore rises by a few bodies over eight pairs: when the eight lie within eight bodies in
// a row, one load of those bodies and a permute replace eight loads (the same values).
struct FirstLanes {
  bool packed;          // the eight lie in [base, base + 8)
  std::uint32_t base;
  __m512i offset;       // lane q: first[q] - base
};
inline FirstLanes first_lanes(const std::uint32_t* q, long bodies) {
  FirstLanes l{q[7] - q[0] < 8 && q[0] + 8L <= bodies, q[0], _mm512_setzero_si512()};
  if (l.packed) {
    const __m256i ids = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q));
    l.offset = _mm512_cvtepu32_epi64(_mm256_sub_epi32(ids, _mm256_set1_epi32(static_cast<int>(q[0]))));
  }
  return l;
}
inline __m512d gather_first(const double* base, const std::uint32_t* q, const FirstLanes& l) {
  return l.packed ? _mm512_permutexvar_pd(l.offset, _mm512_loadu_pd(base + l.base)) : gather(base, q);
}
// d - box where d > box/2, d + box where d < -box/2: minimum_image() lane by lane.
inline __m512d minimum_image8(__m512d d, __m512d half, __m512d neg_half, __m512d box) {
  d = _mm512_mask_sub_pd(d, _mm512_cmp_pd_mask(d, half, _CMP_GT_OQ), d, box);
  return _mm512_mask_add_pd(d, _mm512_cmp_pd_mask(d, neg_half, _CMP_LT_OQ), d, box);
}

// The eight touching flags of a block, as scalar code sets them: bit 0 = touching now,
// bit 1 = it changed. `now` holds one bit per lane.
inline void update_flags(std::uint8_t* flags, unsigned now) {
  std::uint64_t w;
  std::memcpy(&w, flags, 8);
  // Lane q's bit to bit 8q: spread the mask over the bytes.
  const std::uint64_t t = _pdep_u64(now, 0x0101010101010101ull);
  w = t | (((w & 0x0101010101010101ull) ^ t) << 1);
  std::memcpy(flags, &w, 8);
}

}  // namespace

// The second bodies of a block of pairs lie up to about 150 ids above its first ones (ids
// follow space in short columns), and gathered loads do not train the hardware's stream
// prefetcher: so the bodies this far ahead are asked for in advance. At 971k grains, where
// the bodies come from DRAM, it took 2.5% off a step (192 against 0, 320 and 512); at 15k
// it changed nothing (tests/bench/profile.md). A prefetch never changes a value.
constexpr long kPrefetchAhead = 192;
// The pair arrays (ids, flags, springs, the force buffers written) are read in order, but
// with the bodies' arrays they are more streams than the prefetcher follows: at 971k grains
// asking for them 128 pairs ahead took 3-5% off a step (two alternated sets; 256: about
// the same; 512: 1%). Since the arrays start pages (engine/page_array.hpp), 64 ahead is
// about 2% faster again at 971k (medians 11.11 against 11.31 ns over four alternated runs;
// 32 read 11.08-11.20, 96 11.11-12.46) and the same at 243k. At 15k, where they are in
// cache, asking cost 1.3%: so it is done only from kPrefetchPairsFrom bodies on.
constexpr long kPairPrefetchAhead = 64;
template <bool Friction>
void pair_forces_avx512(const PairForceArgs& a, long begin, long end) {
  const __m512d zero = _mm512_setzero_pd(), one = _mm512_set1_pd(1.0);
  const __m512d sign = _mm512_set1_pd(-0.0);
  const __m512d box_x = _mm512_set1_pd(a.lx), half_x = _mm512_set1_pd(0.5 * a.lx), neg_half_x = _mm512_set1_pd(-(0.5 * a.lx));
  const __m512d box_y = _mm512_set1_pd(a.ly), half_y = _mm512_set1_pd(0.5 * a.ly), neg_half_y = _mm512_set1_pd(-(0.5 * a.ly));
  const __m512d kn = _mm512_set1_pd(a.kn), eta_n = _mm512_set1_pd(a.eta_n);
  const __m512d neg_kt = _mm512_set1_pd(-a.kt), kt = _mm512_set1_pd(a.kt), eta_t = _mm512_set1_pd(a.eta_t);
  const __m512d mu = _mm512_set1_pd(a.mu), dt = _mm512_set1_pd(a.dt);
  long k = begin;
  for (; k + 8 <= end; k += 8) {
    const std::uint32_t* i = a.first + k;
    const std::uint32_t* j = a.second + k;
    const FirstLanes fi = first_lanes(i, a.bodies);
    if (const long far = k + kPairPrefetchAhead; a.prefetch_pairs && far < end) {
      __builtin_prefetch(a.first + far);
      __builtin_prefetch(a.second + far);
      __builtin_prefetch(a.touching + far, 1);
      __builtin_prefetch(a.fxy + 2 * far, 1);
      if (far + 4 < end) __builtin_prefetch(a.fxy + 2 * far + 8, 1);  // its second line, in the array
      if (Friction) {
        __builtin_prefetch(a.spring + far, 1);
        __builtin_prefetch(a.ft + far, 1);
      }
      __builtin_prefetch(a.incident + 2 * far);  // far < end: in the list; 16 entries, one line
    }
    if (const long ahead = static_cast<long>(i[0]) + kPrefetchAhead; ahead < a.bodies) {
      __builtin_prefetch(a.x + ahead);
      __builtin_prefetch(a.y + ahead);
      __builtin_prefetch(a.vx + ahead);
      __builtin_prefetch(a.vy + ahead);
      if (Friction) __builtin_prefetch(a.omega + ahead);
      __builtin_prefetch(a.radius + ahead);
    }
    const __m512d dx = minimum_image8(_mm512_sub_pd(gather_first(a.x, i, fi), gather(a.x, j)), half_x, neg_half_x, box_x);
    __m512d dy = _mm512_sub_pd(gather_first(a.y, i, fi), gather(a.y, j));
    if (a.periodic_y) dy = minimum_image8(dy, half_y, neg_half_y, box_y);
    const __m512d ri = gather_first(a.radius, i, fi), rj = gather(a.radius, j);
    const __m512d reach = _mm512_add_pd(ri, rj);
    const __m512d r2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
    const __mmask8 touch = _mm512_cmp_pd_mask(r2, _mm512_mul_pd(reach, reach), _CMP_LT_OQ);
    if (touch == 0) {
      // All eight apart: as in the scalar loop, only pairs that just parted are written, and
      // last step's change flags cleared. That is rare, so the scalar loop does it (its
      // arithmetic is this loop's, so it finds the same pairs apart).
      std::uint64_t was;
      std::memcpy(&was, a.touching + k, 8);
      if (was != 0) {
        pair_forces_scalar<Friction>(a, k, k + 8);
      } else if (a.zero_apart) {
        _mm512_storeu_pd(a.fxy + 2 * k, _mm512_setzero_pd());
        _mm512_storeu_pd(a.fxy + 2 * k + 8, _mm512_setzero_pd());
        if (Friction) _mm512_storeu_pd(a.ft + k, _mm512_setzero_pd());
      }
      continue;
    }
    // Lanes that are apart compute garbage and are set to +0 at the end, which is what the
    // scalar loop leaves in their buffers.
    const __m512d r = _mm512_sqrt_pd(r2);
    const __mmask8 has_normal = _mm512_cmp_pd_mask(r, zero, _CMP_GT_OQ);
    const __m512d nx = _mm512_mask_div_pd(one, has_normal, dx, r);
    const __m512d ny = _mm512_maskz_div_pd(has_normal, dy, r);
    const __m512d overlap = _mm512_sub_pd(reach, r);
    const __m512d dvx = _mm512_sub_pd(gather_first(a.vx, i, fi), gather(a.vx, j));
    const __m512d dvy = _mm512_sub_pd(gather_first(a.vy, i, fi), gather(a.vy, j));
    __m512d fn = _mm512_sub_pd(_mm512_mul_pd(kn, overlap),
                               _mm512_mul_pd(eta_n, _mm512_add_pd(_mm512_mul_pd(dvx, nx), _mm512_mul_pd(dvy, ny))));
    if (a.clip) fn = _mm512_mask_mov_pd(fn, _mm512_cmp_pd_mask(fn, zero, _CMP_LT_OQ), zero);
    __m512d fx = _mm512_mul_pd(fn, nx), fy = _mm512_mul_pd(fn, ny);
    if (Friction) {
      const __m512d tx = _mm512_xor_pd(ny, sign), ty = nx;
      const __m512d spin = _mm512_add_pd(_mm512_mul_pd(ri, gather_first(a.omega, i, fi)), _mm512_mul_pd(rj, gather(a.omega, j)));
      const __m512d slip = _mm512_sub_pd(_mm512_add_pd(_mm512_mul_pd(dvx, tx), _mm512_mul_pd(dvy, ty)), spin);
      __m512d xi = _mm512_add_pd(_mm512_loadu_pd(a.spring + k), _mm512_mul_pd(slip, dt));
      __m512d ft = _mm512_sub_pd(_mm512_mul_pd(neg_kt, xi), _mm512_mul_pd(eta_t, slip));
      const __m512d limit = _mm512_mul_pd(mu, _mm512_abs_pd(fn));
      const __mmask8 sliding = _mm512_cmp_pd_mask(_mm512_abs_pd(ft), limit, _CMP_GT_OQ);
      const __m512d coulomb =
          _mm512_mask_mov_pd(_mm512_xor_pd(limit, sign), _mm512_cmp_pd_mask(ft, zero, _CMP_GT_OQ), limit);
      // The rescaled spring only where sliding (a masked division: no work elsewhere).
      xi = _mm512_mask_div_pd(xi, sliding, _mm512_xor_pd(_mm512_add_pd(coulomb, _mm512_mul_pd(eta_t, slip)), sign), kt);
      ft = _mm512_mask_mov_pd(ft, sliding, coulomb);
      _mm512_storeu_pd(a.spring + k, _mm512_maskz_mov_pd(touch, xi));
      _mm512_storeu_pd(a.ft + k, _mm512_maskz_mov_pd(touch, ft));
      fx = _mm512_add_pd(fx, _mm512_mul_pd(ft, tx));
      fy = _mm512_add_pd(fy, _mm512_mul_pd(ft, ty));
    }
    {  // x and y side by side: lanes 0-3 of each, then lanes 4-7 (index 8 + q is y's lane q)
      const __m512d x = _mm512_maskz_mov_pd(touch, fx), y = _mm512_maskz_mov_pd(touch, fy);
      const __m512i low = _mm512_set_epi64(11, 3, 10, 2, 9, 1, 8, 0), high = _mm512_set_epi64(15, 7, 14, 6, 13, 5, 12, 4);
      _mm512_storeu_pd(a.fxy + 2 * k, _mm512_permutex2var_pd(x, low, y));
      _mm512_storeu_pd(a.fxy + 2 * k + 8, _mm512_permutex2var_pd(x, high, y));
    }
    update_flags(a.touching + k, touch);
  }
  // Four to seven pairs left: the AVX2 loop takes four of them, the scalar loop the rest
  // (both bitwise the same operations).
  pair_forces_avx2<Friction>(a, k, end);
}

template void pair_forces_avx512<true>(const PairForceArgs&, long, long);
template void pair_forces_avx512<false>(const PairForceArgs&, long, long);

}  // namespace dragsim
