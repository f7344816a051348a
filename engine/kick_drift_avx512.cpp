// The AVX-512 kick-drift loop (engine/kick_drift.hpp). This file alone is compiled with
// -mavx512f -mavx512dq, and -ffp-contract=off: no fused multiply-add, so every lane rounds
// as the scalar loop does (-mno-fma cannot do that with AVX-512; CMakeLists.txt). It uses
// no inline function from a shared header, so no AVX-512 copy of one can be linked into
// scalar code.
#include <immintrin.h>

#include <stdexcept>

#include "engine/kick_drift.hpp"

namespace dragsim {

namespace {

struct Factors {
  __m512d inv_mass, spin_decay, spin_gain;  // the plate's x-force, which needs the mass, is not kept here
};

// kick_body (engine/kick_body.hpp) on eight bodies: rolling resistance exactly, the
// translational kick, then MODEL.md's plate-friction rule for the bodies that move.
// With `moving` and `predicted_vx` (plate friction only): the lanes whose body moves, and
// vx before the plate's rule (kick_body's pred_x), for the plate's force.
template <bool PlateFriction>
inline void kick8(__m512d& omega, __m512d& vx, __m512d& vy, __m512d fx, __m512d fy, __m512d torque,
                  const Factors& f, __m512d h, __m512d plate_dv, __mmask8* moving = nullptr,
                  __m512d* predicted_vx = nullptr) {
  omega = _mm512_add_pd(_mm512_mul_pd(omega, f.spin_decay), _mm512_mul_pd(torque, f.spin_gain));
  vx = _mm512_add_pd(vx, _mm512_mul_pd(_mm512_mul_pd(h, fx), f.inv_mass));
  vy = _mm512_add_pd(vy, _mm512_mul_pd(_mm512_mul_pd(h, fy), f.inv_mass));
  if (PlateFriction) {
    const __mmask8 moves = _mm512_cmp_pd_mask(f.inv_mass, _mm512_setzero_pd(), _CMP_NEQ_UQ);
    if (moving) *moving = moves;
    if (predicted_vx) *predicted_vx = vx;
    const __m512d speed = _mm512_sqrt_pd(_mm512_add_pd(_mm512_mul_pd(vx, vx), _mm512_mul_pd(vy, vy)));
    const __mmask8 stops = moves & _mm512_cmp_pd_mask(speed, plate_dv, _CMP_LE_OQ);
    const __mmask8 slides = moves & static_cast<__mmask8>(~stops);
    const __m512d scale = _mm512_maskz_div_pd(slides, plate_dv, speed);
    vx = _mm512_mask_sub_pd(_mm512_mask_mov_pd(vx, stops, _mm512_setzero_pd()), slides, vx, _mm512_mul_pd(scale, vx));
    vy = _mm512_mask_sub_pd(_mm512_mask_mov_pd(vy, stops, _mm512_setzero_pd()), slides, vy, _mm512_mul_pd(scale, vy));
  }
}

// p wrapped into [0, box) as the scalar drift does it; the (rare) image changes are written
// one by one.
inline __m512d wrap8(__m512d p, std::int32_t* image, __m512d box) {
  const __mmask8 above = _mm512_cmp_pd_mask(p, box, _CMP_GE_OQ);
  const __mmask8 below = _mm512_cmp_pd_mask(p, _mm512_setzero_pd(), _CMP_LT_OQ);
  if ((above | below) == 0) return p;
  p = _mm512_mask_add_pd(_mm512_mask_sub_pd(p, above, p, box), below, p, box);
  for (int q = 0; q < 8; ++q) image[q] += ((above >> q) & 1) - ((below >> q) & 1);
  return p;
}

}  // namespace

// Of the kick's arrays only the classes are not in cache from the chunk's pair loop and
// gather, and at 10^6 grains each chunk's kick began its stream from DRAM anew: asked for
// this far ahead (into the next chunk at a chunk's end), a 971k step took about 2% less, and
// 15k the same (tests/bench/profile.md), so it is done at every size. One line holds 16
// classes: every line is asked for twice, which cost nothing measurable. A prefetch never
// changes a value.
constexpr long kClassAhead = 256;

namespace {

// Sampled: the sampled step's pass (FinishPendingKick too), which also writes each body's
// momentum and plate force between the kicks.
template <bool PlateFriction, bool FinishPendingKick, bool Sampled>
double kick_drift8(const KickDriftArgs& a, long begin, long end, long first_grain) {
  static_assert(!Sampled || FinishPendingKick, "a sampled pass finishes the pending kick");
  // One register per factor, indexed by class: a permute instead of a load per body.
  alignas(64) double table[4][kMaxVectorKickClasses] = {};  // classes past the last are never indexed
  for (int c = 0; c < a.classes && c < kMaxVectorKickClasses; ++c) {
    table[0][c] = a.factors[c].inv_mass;
    table[1][c] = a.factors[c].spin_decay;
    table[2][c] = a.factors[c].spin_gain;
    table[3][c] = a.factors[c].mass;
  }
  const __m512d inv_mass_of = _mm512_load_pd(table[0]), spin_decay_of = _mm512_load_pd(table[1]);
  const __m512d spin_gain_of = _mm512_load_pd(table[2]), mass_of = _mm512_load_pd(table[3]);
  const __m512d h = _mm512_set1_pd(a.h), dt = _mm512_set1_pd(a.dt), plate_dv = _mm512_set1_pd(a.plate_dv);
  const __m512d lx = _mm512_set1_pd(a.lx), ly = _mm512_set1_pd(a.ly);
  if ((end - begin) % 8 != 0) throw std::invalid_argument("kick_drift_avx512: a range of whole groups of eight bodies");
  __m512d fastest8 = _mm512_setzero_pd();
  for (long i = begin; i < end; i += 8) {
    if (i + kClassAhead < a.bodies) __builtin_prefetch(a.kick_class + i + kClassAhead);
    const __m512i kind = _mm512_cvtepu32_epi64(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(a.kick_class + i)));
    const Factors f{_mm512_permutexvar_pd(kind, inv_mass_of), _mm512_permutexvar_pd(kind, spin_decay_of),
                    _mm512_permutexvar_pd(kind, spin_gain_of)};
    const __m512d fx = _mm512_loadu_pd(a.fx + i), fy = _mm512_loadu_pd(a.fy + i);
    // Without spins, omega and torque are +0 in memory: the same values without the loads.
    const __m512d torque = a.spins ? _mm512_loadu_pd(a.torque + i) : _mm512_setzero_pd();
    __m512d omega = a.spins ? _mm512_loadu_pd(a.omega + i) : _mm512_setzero_pd();
    __m512d vx = _mm512_loadu_pd(a.vx + i), vy = _mm512_loadu_pd(a.vy + i);
    if (Sampled) {
      __mmask8 moves = 0;
      __m512d predicted_vx = vx;
      kick8<PlateFriction>(omega, vx, vy, fx, fy, torque, f, h, plate_dv, &moves, &predicted_vx);
      const __m512d mass = _mm512_permutexvar_pd(kind, mass_of);
      const long at = i - a.sample_from;
      _mm512_storeu_pd(a.momentum_x + at, _mm512_mul_pd(mass, vx));
      _mm512_storeu_pd(a.momentum_y + at, _mm512_mul_pd(mass, vy));
      if (PlateFriction)
        _mm512_storeu_pd(a.plate_fx + at, _mm512_maskz_div_pd(moves, _mm512_mul_pd(mass, _mm512_sub_pd(vx, predicted_vx)), h));
    } else if (FinishPendingKick) {
      kick8<PlateFriction>(omega, vx, vy, fx, fy, torque, f, h, plate_dv);
    }
    kick8<PlateFriction>(omega, vx, vy, fx, fy, torque, f, h, plate_dv);
    if (a.spins) _mm512_storeu_pd(a.omega + i, omega);
    _mm512_storeu_pd(a.vx + i, vx);
    _mm512_storeu_pd(a.vy + i, vy);
    _mm512_storeu_pd(a.x + i, wrap8(_mm512_add_pd(_mm512_loadu_pd(a.x + i), _mm512_mul_pd(dt, vx)), a.image_x + i, lx));
    __m512d y = _mm512_add_pd(_mm512_loadu_pd(a.y + i), _mm512_mul_pd(dt, vy));
    if (a.periodic_y) y = wrap8(y, a.image_y + i, ly);
    _mm512_storeu_pd(a.y + i, y);
    // std::max(fastest, v2) keeps fastest when v2 is NaN; so does max_pd(v2, fastest).
    const __m512d v2 = _mm512_add_pd(_mm512_mul_pd(vx, vx), _mm512_mul_pd(vy, vy));
    const __mmask8 grains = i >= first_grain ? 0xFF : static_cast<__mmask8>(0xFF << (first_grain - i));
    fastest8 = _mm512_mask_max_pd(fastest8, grains, v2, fastest8);
  }
  alignas(64) double lanes[8];
  _mm512_store_pd(lanes, fastest8);
  double fastest = 0.0;
  for (double v2 : lanes) fastest = fastest < v2 ? v2 : fastest;
  return fastest;
}

}  // namespace

template <bool PlateFriction, bool FinishPendingKick>
double kick_drift_avx512(const KickDriftArgs& a, long begin, long end, long first_grain) {
  return kick_drift8<PlateFriction, FinishPendingKick, false>(a, begin, end, first_grain);
}

template <bool PlateFriction>
double sampled_kick_drift_avx512(const KickDriftArgs& a, long begin, long end, long first_grain) {
  return kick_drift8<PlateFriction, true, true>(a, begin, end, first_grain);
}

template double sampled_kick_drift_avx512<false>(const KickDriftArgs&, long, long, long);
template double sampled_kick_drift_avx512<true>(const KickDriftArgs&, long, long, long);
template double kick_drift_avx512<false, false>(const KickDriftArgs&, long, long, long);
template double kick_drift_avx512<false, true>(const KickDriftArgs&, long, long, long);
template double kick_drift_avx512<true, false>(const KickDriftArgs&, long, long, long);
template double kick_drift_avx512<true, true>(const KickDriftArgs&, long, long, long);

}  // namespace dragsim
