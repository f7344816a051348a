// The second half-kick of a step with its per-block sums (the plate's force and the grains'
// momentum, which a sample adds in block order): alone at an advance's end, and fused with
// the next first half-kick and drift in a sampled step.
#include <algorithm>
#include <cstddef>

#include <omp.h>

#include "engine/kick_body.hpp"
#include "engine/kick_drift.hpp"
#include "engine/simulation.hpp"

namespace dragsim {

// Bodies [begin, end), begin on a sum block: the second half-kick, and the plate's force
// and the grains' momentum per block.
template <bool PlateFriction>
void Simulation::half_kick(long begin, long end) {
  Bodies& b = bodies_;
  const double h = 0.5 * model_.dt;
  const double plate_dv = model_.plate_friction * model_.gravity * h;  // mu g h
  const KickFactors* factors = kick_factors_.data();
  const std::uint32_t* kind = kick_class_.data();
  const long first_grain = has_tracer_ ? 1 : 0;
  double plate = 0.0, px = 0.0, py = 0.0;
  for (long i = begin; i < end; ++i) {
    const KickFactors& f = factors[kind[i]];
    const double plate_x = kick_body<PlateFriction>(b, i, h, plate_dv, f);
    if (PlateFriction) plate += plate_x;
    if (i >= first_grain) {  // the same products as sum_grain_momentum (f.mass is mass[i])
      px += f.mass * b.vx[i];
      py += f.mass * b.vy[i];
    }
    if ((i + 1) % kSumBlock == 0 || i + 1 == end) {
      const long block = i / kSumBlock;
      if (PlateFriction) block_plate_fx_[block] = plate;
      block_px_[block] = px;
      block_py_[block] = py;
      plate = px = py = 0.0;
    }
  }
}

// A sampled step (every 10 steps in a run) took about 19% longer than another, on each
// thread of a team alike: half_kick is a second pass over the chunk's bodies (bound by its
// loads and stores, not by its sums), about 1.6% of a run's time in all. Here
// the vector loop does the two kicks and the drift in one pass, as kick_drift does, and
// leaves each body's products for the sums in the thread's scratch between the kicks; the
// sums are then half_kick's, in its order. The first block (the tracer's, whose state the
// sample takes between the kicks) and any scene the vector loop does not take go the two
// loops' way.
template <bool PlateFriction>
double Simulation::sampled_kick_drift(long begin, long end) {
  const auto thread = static_cast<std::size_t>(omp_get_thread_num());
  // The scratch holds a pass chunk (reserve_sample_scratch before the steps): a longer
  // range, which force_pass never asks for, would take the two loops.
  const bool fused = vector_kicks() && thread < sample_scratch_.size() &&
                     static_cast<long>(sample_scratch_[thread].momentum_x.size()) >= end - begin &&
                     (!PlateFriction || static_cast<long>(sample_scratch_[thread].plate_fx.size()) >= end - begin);
  double fastest = 0.0;
  long from = begin;
  if (!fused || begin == 0) {
    const long to = fused ? std::min(end, kSumBlock) : end;
    half_kick<PlateFriction>(begin, to);
    if (begin == 0 && to > 0) tracer_at_sample_ = tracer_part();
    fastest = kick_drift<PlateFriction, false>(begin, to);
    from = to;
  }
  if (from >= end) return fastest;
  SampleScratch& s = sample_scratch_[thread];
  Bodies& b = bodies_;
  KickDriftArgs a = kick_drift_args();
  a.momentum_x = s.momentum_x.data();
  a.momentum_y = s.momentum_y.data();
  a.plate_fx = PlateFriction ? s.plate_fx.data() : nullptr;
  a.sample_from = from;
  const long first_grain = has_tracer_ ? 1 : 0;
  const long vector_end = from + (end - from) / 8 * 8;
  fastest = std::max(fastest, sampled_kick_drift_avx512<PlateFriction>(a, from, vector_end, first_grain));
  for (long i = vector_end; i < end; ++i) {
    const KickFactors& f = a.factors[a.kick_class[i]];
    const double plate_x = kick_body<PlateFriction>(b, i, a.h, a.plate_dv, f);
    const auto at = static_cast<std::size_t>(i - from);
    s.momentum_x[at] = f.mass * b.vx[i];
    s.momentum_y[at] = f.mass * b.vy[i];
    if (PlateFriction) s.plate_fx[at] = plate_x;
    kick_body<PlateFriction>(b, i, a.h, a.plate_dv, f);
    drift_body(b, i, a.dt, a.lx, a.ly, a.periodic_y);
    if (i >= first_grain) fastest = std::max(fastest, b.vx[i] * b.vx[i] + b.vy[i] * b.vy[i]);
  }
  add_sample_sums<PlateFriction>(from, end, s);
  return fastest;
}

// half_kick's sums of bodies [begin, end) from the scratch (body i at i - begin), in its
// order: per block in body order, and a block that the range cuts summed over its part.
// Every body here is a grain (the tracer, body 0, takes half_kick). Whole blocks go four
// side by side: a block's sum is a chain of 64 dependent additions, and in a loop with
// nothing else the chain's latency is its cost.
template <bool PlateFriction>
void Simulation::add_sample_sums(long begin, long end, const SampleScratch& s) {
  const double* mx = s.momentum_x.data();  // body i at i - begin
  const double* my = s.momentum_y.data();
  const double* pf = PlateFriction ? s.plate_fx.data() : nullptr;
  constexpr long kSide = 4;
  long i = begin;
  if (i % kSumBlock == 0) {
    for (; i + kSide * kSumBlock <= end; i += kSide * kSumBlock) {
      double px0 = 0.0, px1 = 0.0, px2 = 0.0, px3 = 0.0, py0 = 0.0, py1 = 0.0, py2 = 0.0, py3 = 0.0;
      double p0 = 0.0, p1 = 0.0, p2 = 0.0, p3 = 0.0;
      for (long k = i - begin; k < i - begin + kSumBlock; ++k) {
        px0 += mx[k];
        px1 += mx[k + kSumBlock];
        px2 += mx[k + 2 * kSumBlock];
        px3 += mx[k + 3 * kSumBlock];
        py0 += my[k];
        py1 += my[k + kSumBlock];
        py2 += my[k + 2 * kSumBlock];
        py3 += my[k + 3 * kSumBlock];
        if (PlateFriction) {
          p0 += pf[k];
          p1 += pf[k + kSumBlock];
          p2 += pf[k + 2 * kSumBlock];
          p3 += pf[k + 3 * kSumBlock];
        }
      }
      const long block = i / kSumBlock;
      const double px[] = {px0, px1, px2, px3}, py[] = {py0, py1, py2, py3}, plate[] = {p0, p1, p2, p3};
      for (long l = 0; l < kSide; ++l) {
        const auto at = static_cast<std::size_t>(block + l);
        if (PlateFriction) block_plate_fx_[at] = plate[l];
        block_px_[at] = px[l];
        block_py_[at] = py[l];
      }
    }
  }
  double plate = 0.0, px = 0.0, py = 0.0;
  for (; i < end; ++i) {
    if (PlateFriction) plate += pf[i - begin];
    px += mx[i - begin];
    py += my[i - begin];
    if ((i + 1) % kSumBlock == 0 || i + 1 == end) {
      const auto block = static_cast<std::size_t>(i / kSumBlock);
      if (PlateFriction) block_plate_fx_[block] = plate;
      block_px_[block] = px;
      block_py_[block] = py;
      plate = px = py = 0.0;
    }
  }
}

void Simulation::reserve_sample_scratch(bool sampled) {
  if (!sampled) return;
  // A chunk never holds more than the bodies (rounded up to a block).
  const auto room = static_cast<std::size_t>(
      std::min(pass_chunk_, sum_blocks(static_cast<long>(bodies_.size())) * kSumBlock));
  const bool plate = model_.has_plate_friction();
  sample_scratch_.resize(static_cast<std::size_t>(threads_));
  for (SampleScratch& s : sample_scratch_) {
    if (s.momentum_x.size() >= room && (!plate || s.plate_fx.size() >= room)) continue;
    s.momentum_x.resize(room);
    s.momentum_y.resize(room);
    if (plate) s.plate_fx.resize(room);
  }
}

std::size_t Simulation::sample_scratch_bytes() const {
  std::size_t bytes = 0;
  for (const SampleScratch& s : sample_scratch_)
    bytes += (s.momentum_x.capacity() + s.momentum_y.capacity() + s.plate_fx.capacity()) * sizeof(double);
  return bytes;
}

template void Simulation::half_kick<false>(long, long);
template void Simulation::half_kick<true>(long, long);
template double Simulation::sampled_kick_drift<false>(long, long);
template double Simulation::sampled_kick_drift<true>(long, long);

}  // namespace dragsim
