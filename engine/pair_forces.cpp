#include "engine/pair_forces.hpp"

#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

#include "engine/contact_list.hpp"
#include "engine/kick_drift.hpp"

namespace dragsim {

template <bool Friction>
void pair_forces_scalar(const PairForceArgs& a, long begin, long end) {
  for (long k = begin; k < end; ++k) {
    const std::uint32_t i = a.first[k], j = a.second[k];
    const double dx = minimum_image(a.x[i] - a.x[j], a.lx);
    const double dy_raw = a.y[i] - a.y[j];
    const double dy = a.periodic_y ? minimum_image(dy_raw, a.ly) : dy_raw;
    const double reach = a.radius[i] + a.radius[j];
    const double r2 = dx * dx + dy * dy;
    const std::uint8_t touching = r2 < reach * reach;
    if (!touching) {
      if (a.zero_apart) {  // the slots were another pair's
        a.fxy[2 * k] = 0.0;
        a.fxy[2 * k + 1] = 0.0;
        if (Friction) a.ft[k] = 0.0;
      }
      // Most candidate pairs stay apart; their buffers already hold +0, so write only when
      // the pair has just parted (the force becomes exactly +0 and the spring forgets), or
      // to clear last step's change flag.
      const std::uint8_t was = a.touching[k];
      if (was) {
        a.touching[k] = static_cast<std::uint8_t>((was & 1u) << 1);
        if (was & 1u) {
          a.fxy[2 * k] = 0.0;
          a.fxy[2 * k + 1] = 0.0;
          if (Friction) {
            a.ft[k] = 0.0;
            a.spring[k] = 0.0;
          }
        }
      }
      continue;
    }
    a.touching[k] = static_cast<std::uint8_t>(1u | ((a.touching[k] & 1u) ^ 1u) << 1);
    const double r = std::sqrt(r2);
    // Coincident centres have no normal; push along +x rather than divide by zero.
    const double nx = r > 0.0 ? dx / r : 1.0, ny = r > 0.0 ? dy / r : 0.0;
    const double overlap = reach - r;
    const double dvx = a.vx[i] - a.vx[j], dvy = a.vy[i] - a.vy[j];
    double fn = a.kn * overlap - a.eta_n * (dvx * nx + dvy * ny);
    if (a.clip && fn < 0.0) fn = 0.0;
    double fx = fn * nx, fy = fn * ny;
    if (Friction) {
      // t = e_z x n; contact-point slip v_t = v_ij . t - (R_i w_i + R_j w_j).
      const double tx = -ny, ty = nx;
      const double slip = dvx * tx + dvy * ty - (a.radius[i] * a.omega[i] + a.radius[j] * a.omega[j]);
      double xi = a.spring[k] + slip * a.dt;
      double ft = -a.kt * xi - a.eta_t * slip;
      const double limit = a.mu * std::fabs(fn);
      if (std::fabs(ft) > limit) {  // sliding: Coulomb force, spring rescaled (Cundall-Strack)
        ft = ft > 0.0 ? limit : -limit;
        xi = -(ft + a.eta_t * slip) / a.kt;
      }
      a.spring[k] = xi;
      a.ft[k] = ft;
      fx += ft * tx;
      fy += ft * ty;
    }
    a.fxy[2 * k] = fx;
    a.fxy[2 * k + 1] = fy;
  }
}

template void pair_forces_scalar<true>(const PairForceArgs&, long, long);
template void pair_forces_scalar<false>(const PairForceArgs&, long, long);

#if !DRAGSIM_AVX2_KERNEL
// Built without the vector files (not x86-64): the scalar loop only.
template <bool Friction>
void pair_forces_avx2(const PairForceArgs& a, long begin, long end) {
  pair_forces_scalar<Friction>(a, begin, end);
}
template <bool Friction>
void pair_forces_avx512(const PairForceArgs& a, long begin, long end) {
  pair_forces_scalar<Friction>(a, begin, end);
}
template void pair_forces_avx2<true>(const PairForceArgs&, long, long);
template void pair_forces_avx2<false>(const PairForceArgs&, long, long);
template void pair_forces_avx512<true>(const PairForceArgs&, long, long);
template void pair_forces_avx512<false>(const PairForceArgs&, long, long);
// Never chosen there (cpu_has_avx512() is false); defined so that the engine links.
template <bool PlateFriction, bool FinishPendingKick>
double kick_drift_avx512(const KickDriftArgs&, long, long, long) {
  throw std::logic_error("kick_drift_avx512 called in a build without the AVX-512 files");
}
template double kick_drift_avx512<false, false>(const KickDriftArgs&, long, long, long);
template double kick_drift_avx512<false, true>(const KickDriftArgs&, long, long, long);
template double kick_drift_avx512<true, false>(const KickDriftArgs&, long, long, long);
template double kick_drift_avx512<true, true>(const KickDriftArgs&, long, long, long);
template <bool PlateFriction>
double sampled_kick_drift_avx512(const KickDriftArgs&, long, long, long) {
  throw std::logic_error("sampled_kick_drift_avx512 called in a build without the AVX-512 files");
}
template double sampled_kick_drift_avx512<false>(const KickDriftArgs&, long, long, long);
template double sampled_kick_drift_avx512<true>(const KickDriftArgs&, long, long, long);
#endif

bool cpu_has_avx2() {
#if DRAGSIM_AVX2_KERNEL
  return __builtin_cpu_supports("avx2");
#else
  return false;
#endif
}

bool cpu_has_avx512() {
#if DRAGSIM_AVX2_KERNEL
  // AVX2 too: the AVX-512 pair loop hands its last pairs to the AVX2 one.
  return cpu_has_avx2() && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
         __builtin_cpu_supports("bmi2");
#else
  return false;
#endif
}

PairKernel resolve_pair_kernel(PairKernel requested) {
  if (requested == PairKernel::scalar) return PairKernel::scalar;
  if (requested != PairKernel::avx2 && cpu_has_avx512()) return PairKernel::avx512;
  return cpu_has_avx2() ? PairKernel::avx2 : PairKernel::scalar;
}

const char* pair_kernel_name(PairKernel kernel) {
  switch (kernel) {
    case PairKernel::scalar: return "scalar";
    case PairKernel::avx2: return "avx2";
    case PairKernel::avx512: return "avx512";
    default: return "automatic";
  }
}

PairKernel parse_pair_kernel(const char* name) {
  for (PairKernel k : {PairKernel::automatic, PairKernel::scalar, PairKernel::avx2, PairKernel::avx512})
    if (std::strcmp(name, pair_kernel_name(k)) == 0) return k;
  throw std::invalid_argument(std::string("unknown pair kernel '") + name +
                              "' (expected automatic, scalar, avx2 or avx512)");
}

}  // namespace dragsim
