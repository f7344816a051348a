// Velocity Verlet step (as LAMMPS fix nve/sphere): half-kick, drift, forces from the
// half-step velocities, half-kick. Fixed order: pair forces go to a buffer in canonical
// pair order, then each body gathers its pairs by ascending partner id, so threads only
// split work and never change a sum. No allocation in the step loop except at list
// rebuilds; no libm call but sqrt on the state path (exp is taken once, at setup).
#include "engine/simulation.hpp"

#include "engine/contact_flags.hpp"
#include "engine/early_runs.hpp"
#include "engine/kick_body.hpp"
#include "engine/pair_forces.hpp"
#include "engine/pair_sum.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <map>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <stdexcept>
#include <string>

#include <omp.h>

namespace dragsim {

namespace {
// The calling thread's index in its team (0 outside a parallel region).
std::size_t thread_index() { return static_cast<std::size_t>(omp_get_thread_num()); }
}  // namespace

Simulation::Simulation(const Model& model, Bodies bodies, bool has_tracer, int threads)
    : Simulation(model, std::move(bodies), has_tracer, threads, RestoreTag{}) {
  rebuild_contacts();
  force_pass(AfterForces::nothing, 0);  // outside a team: no pass number
  spins_stay_zero_ = spins_are_zero_for_good();  // the pass may have zeroed a torque given
}

// Everything but the first force evaluation: factors, drives and the constant forces.
Simulation::Simulation(const Model& model, Bodies bodies, bool has_tracer, int threads, RestoreTag)
    : model_(model), bodies_(std::move(bodies)), has_tracer_(has_tracer) {
  // Its force evaluation shares bodies among the innermost team (see step()).
  if (omp_in_parallel()) throw std::logic_error("a Simulation cannot be built inside a parallel region");
  set_threads(threads);
  bodies_.shrink_to_fit();
  const std::size_t n = bodies_.size();
  if (n == 0) throw std::invalid_argument("a scene needs at least one body");
  if (!(model_.dt > 0.0)) throw std::invalid_argument("dt must be positive");
  wall_spring_bottom_.assign(n, 0.0);
  wall_spring_top_.assign(n, 0.0);
  // Sums for the force balance and the grains' momentum, per block of bodies; none for
  // features the scene does not have.
  const auto blocks = static_cast<std::size_t>(sum_blocks(static_cast<long>(n)));
  if (model_.has_walls()) block_wall_fx_.assign(blocks, 0.0);
  if (model_.has_plate_friction()) block_plate_fx_.assign(blocks, 0.0);
  block_px_.assign(blocks, 0.0);
  block_py_.assign(blocks, 0.0);
  if (model_.has_walls()) wall_touching_.assign(n, 0);
  if (has_tracer_ && model_.tracer_drive == TracerDrive::velocity)
    bodies_.inv_mass[0] = 0.0;  // prescribed velocity: contact forces do not move it
  // The kick's per-body constants, shared by all bodies that have the same bits (two
  // grain sizes and the tracer in MODEL.md's scenes): the kicks then read a 4-byte class
  // instead of 32 bytes per body, and the values, so the bits, are the same.
  const double h = 0.5 * model_.dt;
  std::map<std::array<std::uint64_t, 4>, std::uint32_t> classes;
  kick_class_.resize(n);
  for (std::size_t b = 0; b < n; ++b) {
    if (!(has_tracer_ && b == 0 && model_.tracer_drive == TracerDrive::velocity))
      bodies_.inv_mass[b] = 1.0 / bodies_.mass[b];
    KickFactors f{bodies_.inv_mass[b], bodies_.mass[b], 1.0, 0.0};
    double zeta = model_.rolling_resistance;
    const bool tracer = has_tracer_ && b == 0;
    if (tracer && model_.tracer_rotation == TracerRotation::free) zeta = 0.0;
    const double inertia = bodies_.inertia[b];
    if (tracer && model_.tracer_rotation == TracerRotation::fixed) {
      f.spin_decay = 0.0;  // omega stays exactly zero
      f.spin_gain = 0.0;
      bodies_.omega[b] = 0.0;
    } else if (zeta > 0.0) {
      // Exact solution of I dw/dt = T - zeta w over h with T held fixed (MODEL.md).
      f.spin_decay = std::exp(-zeta * h / inertia);
      f.spin_gain = (1.0 - f.spin_decay) / zeta;
    } else {
      f.spin_decay = 1.0;  // the zeta -> 0 limit, taken explicitly
      f.spin_gain = h / inertia;
    }
    const std::array<std::uint64_t, 4> key = {std::bit_cast<std::uint64_t>(f.inv_mass), std::bit_cast<std::uint64_t>(f.mass),
                                              std::bit_cast<std::uint64_t>(f.spin_decay),
                                              std::bit_cast<std::uint64_t>(f.spin_gain)};
    const auto [it, added] = classes.emplace(key, static_cast<std::uint32_t>(kick_factors_.size()));
    if (added) kick_factors_.push_back(f);
    kick_class_[b] = it->second;
  }
  kick_class_.shrink_to_fit();
  kick_factors_.shrink_to_fit();
  if (has_tracer_ && model_.tracer_drive == TracerDrive::velocity) {
    bodies_.vx[0] = -model_.tracer_velocity;
    bodies_.vy[0] = 0.0;
  }
  if (has_tracer_ && model_.tracer_drive == TracerDrive::force && model_.tracer_force != 0.0)
    external_.push_back({0, -model_.tracer_force, 0.0});
  for (std::size_t b = has_tracer_ ? 1 : 0; b < n; ++b) grain_mass_ += bodies_.mass[b];
  sum_grain_momentum();
  spins_stay_zero_ = spins_are_zero_for_good();
}

// A scene with no tangential force anywhere (frictionless grains, and no walls with
// friction) has no torque: each gather writes torque +0, and each half-kick makes omega
// omega spin_decay + (+0) spin_gain. Where every omega and torque is +0 already, and each
// class's factors are finite and not negative (so that +0 times them is +0), that is +0
// again, for every body at every step. The AVX-512 kick-drift then neither loads nor stores
// them and the gather does not store the torque (the scalar kicks and a wall contact still
// read them, and the scalar kicks write +0 over +0); the bits are those of the full step
// (Determinism.SpinFreeStepsSkipOmegaAndTorqueWithTheSameBits). Nothing but a kick and a
// gather writes omega or torque after construction, so the answer holds until the end.
bool Simulation::spins_are_zero_for_good() const {
  if (model_.frictional_grains() || (model_.has_walls() && model_.wall_friction > 0.0)) return false;
  for (const KickFactors& f : kick_factors_)
    for (double v : {f.spin_decay, f.spin_gain})
      if (!std::isfinite(v) || std::signbit(v)) return false;
  const Bodies& b = bodies_;
  for (std::size_t i = 0; i < b.size(); ++i)
    if (std::bit_cast<std::uint64_t>(b.omega[i]) != 0 || std::bit_cast<std::uint64_t>(b.torque[i]) != 0) return false;
  return true;
}

void Simulation::set_spin_skipping(bool on) { spins_stay_zero_ = on && spins_are_zero_for_good(); }

// The grains' momentum per block, in the order the half-kick sums it (also at construction,
// so that a fresh or restored engine reports its start state).
void Simulation::sum_grain_momentum() {
  const Bodies& b = bodies_;
  const long n = static_cast<long>(b.size());
  for (long block = 0; block < sum_blocks(n); ++block) {
    double px = 0.0, py = 0.0;
    for (long i = std::max(block * kSumBlock, has_tracer_ ? 1L : 0L); i < std::min(n, (block + 1) * kSumBlock); ++i) {
      px += b.mass[i] * b.vx[i];
      py += b.mass[i] * b.vy[i];
    }
    block_px_[block] = px;
    block_py_[block] = py;
  }
}

Simulation Simulation::restore(const Model& model, EngineState state, bool has_tracer, int threads) {
  const std::size_t n = state.bodies.size();
  if (state.wall_spring_bottom.size() != n || state.wall_spring_top.size() != n)
    throw std::invalid_argument("saved state: wall springs do not match the body count");
  // A branch may switch friction off: springs from a frictional past must not linger on
  // pairs the frictionless kernel never revisits (a plain resume has none to drop).
  if (!model.frictional_grains()) state.springs.clear();
  if (!model.has_walls() || model.wall_friction == 0.0) {
    std::fill(state.wall_spring_bottom.begin(), state.wall_spring_bottom.end(), 0.0);
    std::fill(state.wall_spring_top.begin(), state.wall_spring_top.end(), 0.0);
  }
  Simulation sim(model, std::move(state.bodies), has_tracer, threads, RestoreTag{});
  sim.step_ = state.step;
  sim.wall_spring_bottom_ = std::move(state.wall_spring_bottom);
  sim.wall_spring_top_ = std::move(state.wall_spring_top);
  sim.tracer_contact_x_ = state.tracer_contact_x;
  sim.tracer_contact_y_ = state.tracer_contact_y;
  // Constant forces: the saved fx includes the saved run's; change it only where a
  // branch changed them, so a plain resume keeps every bit.
  auto same = [](const std::vector<ExternalForce>& a, const std::vector<ExternalForce>& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t k = 0; k < a.size(); ++k)
      if (a[k].body != b[k].body || a[k].fx != b[k].fx || a[k].fy != b[k].fy) return false;
    return true;
  };
  if (!same(state.external, sim.external_)) {
    for (const ExternalForce& e : state.external) {
      sim.bodies_.fx[e.body] -= e.fx;
      sim.bodies_.fy[e.body] -= e.fy;
    }
    for (const ExternalForce& e : sim.external_) {
      sim.bodies_.fx[e.body] += e.fx;
      sim.bodies_.fy[e.body] += e.fy;
    }
  }
  sim.step_now_ = sim.step_;
  sim.rebuild_contacts();
  // Put the springs back on their pairs (both lists are in canonical order).
  std::size_t q = 0;
  for (const TangentialSpring& s : state.springs) {
    const auto key = (std::uint64_t{s.first} << 32) | s.second;
    while (q < sim.contacts_.size() &&
           ((std::uint64_t{sim.contacts_.first[q]} << 32) | sim.contacts_.second[q]) < key)
      ++q;
    if (q == sim.contacts_.size() || sim.contacts_.first[q] != s.first || sim.contacts_.second[q] != s.second)
      throw std::invalid_argument("saved state: a tangential spring between bodies " + std::to_string(s.first) +
                                  " and " + std::to_string(s.second) + " belongs to no candidate pair");
    sim.contacts_.tangential_spring[q] = s.xi;
  }
  sim.restore_touching_flags();
  sim.drop_springs_of_contacts_apart();
  sim.pair_forces_known_ = false;  // no evaluation yet: the pair buffers are empty
  return sim;
}

EngineState Simulation::snapshot() const {
  require_complete("snapshot");
  EngineState s;
  s.step = step_;
  s.bodies = bodies_;
  s.wall_spring_bottom = wall_spring_bottom_;
  s.wall_spring_top = wall_spring_top_;
  s.external = external_;
  s.tracer_contact_x = tracer_contact_x_;
  s.tracer_contact_y = tracer_contact_y_;
  for (std::size_t k = 0; k < contacts_.size(); ++k) {
    std::uint64_t bits;
    std::memcpy(&bits, &contacts_.tangential_spring[k], sizeof bits);
    if (bits != 0) s.springs.push_back({contacts_.first[k], contacts_.second[k], contacts_.tangential_spring[k]});
  }
  return s;
}

void Simulation::add_external_force(std::uint32_t body, double fx, double fy) {
  if (body >= bodies_.size()) throw std::out_of_range("external force on a missing body");
  complete_kick();
  external_.push_back({body, fx, fy});
  bodies_.fx[body] += fx;  // keep the stored force consistent with the new total
  bodies_.fy[body] += fy;
}

PairForceArgs Simulation::pair_force_args() {
  const Bodies& b = bodies_;
  return PairForceArgs{b.x.data(), b.y.data(), b.vx.data(), b.vy.data(), b.omega.data(), b.radius.data(),
                       contacts_.first.data(), contacts_.second.data(), contacts_.tangential_spring.data(),
                       contacts_.touching.data(), pair_fxy_.data(), pair_ft_.data(), contacts_.incident.data(),
                       model_.normal_stiffness, model_.normal_damping, model_.tangential_stiffness,
                       model_.tangential_damping, model_.grain_friction, model_.dt, model_.box_x, model_.box_y,
                       model_.y_boundary == YBoundary::periodic, model_.clip_normal_force,
                       static_cast<long>(b.size()), static_cast<long>(b.size()) >= prefetch_pairs_from_};
}

template <bool Friction>
void Simulation::run_pair_kernel(const PairForceArgs& a, long begin, long end) const {
  switch (kernel_) {
    case PairKernel::avx512: pair_forces_avx512<Friction>(a, begin, end); break;
    case PairKernel::avx2: pair_forces_avx2<Friction>(a, begin, end); break;
    default: pair_forces_scalar<Friction>(a, begin, end);
  }
}

// The pair loop on pairs [begin, end) (with the pair ring on: none of its runs).
template <bool Friction>
void Simulation::pair_forces(long begin, long end) {
  if (begin >= end) return;
  const PairForceArgs a = pair_force_args();
  if (!ring_.on) {
    run_pair_kernel<Friction>(a, begin, end);
    return;
  }
  // Into the ring: stretch by stretch that does not cross its end, with the pair arrays
  // seen from the stretch's first pair, so that pair k lands in slot k & mask (and no
  // pointer is formed outside an array).
  for (long k = begin; k < end;) {
    const long stop = std::min(end, (k | ring_.mask) + 1);
    run_pair_kernel<Friction>(ring_args(a, k, k & ring_.mask, Friction), 0, stop - k);
    k = stop;
  }
}

template void Simulation::run_pair_kernel<true>(const PairForceArgs&, long, long) const;  // also pair_ring.cpp's
template void Simulation::run_pair_kernel<false>(const PairForceArgs&, long, long) const;
template void Simulation::pair_forces<true>(long, long);  // also called from headstart.cpp
template void Simulation::pair_forces<false>(long, long);

// Pairs [begin, end) that formed or broke in their last evaluation, in pair order, listed
// while their flags are in this thread's cache.
void Simulation::list_pair_changes(long begin, long end, std::vector<ContactChange>& out) const {
  const std::uint8_t* touch = contacts_.touching.data();
  for_each_flagged(touch, begin, end, kPairChanged, [&](long q) {
    out.push_back({contacts_.first[q], contacts_.second[q], (touch[q] & 1u) != 0});
  });
}

long Simulation::first_pair_of(long body, long from) const {
  const std::uint32_t* first = contacts_.first.data();
  const long pairs = static_cast<long>(contacts_.size());
  const auto id = static_cast<std::uint32_t>(body);
  if (body >= static_cast<long>(bodies_.size())) return pairs;
  // max: where `from` is above the table's answer, no first body below `body` lies at or
  // after it, so the search from it would stop at once.
  if (body % kSumBlock == 0) return std::max(from, block_first_pair_[static_cast<std::size_t>(body / kSumBlock)]);
  // Galloping from `from`: the answer is near it in a pass, and a search over the whole
  // list would miss the cache at each probe.
  long low = from, step = 1;
  while (low + step < pairs && first[low + step] < id) {
    low += step;
    step *= 2;
  }
  const long high = std::min(pairs, low + step + 1);
  return std::lower_bound(first + low, first + high, id) - first;
}

namespace {

// One flat wall contact, in the wall's own frame: n points into the body, t = e_z x n.
// Returns the normal and tangential force components and updates the spring.
struct WallForce { double fn, ft; };
inline WallForce wall_contact(double overlap, double normal_velocity, double slip,
                              double& spring, const Model& m) {
  double fn = m.normal_stiffness * overlap - m.normal_damping * normal_velocity;
  if (m.clip_normal_force && fn < 0.0) fn = 0.0;
  double ft = 0.0;
  if (m.wall_friction > 0.0) {
    double xi = spring + slip * m.dt;
    ft = -m.tangential_stiffness * xi - m.tangential_damping * slip;
    const double limit = m.wall_friction * std::fabs(fn);
    if (std::fabs(ft) > limit) {
      ft = ft > 0.0 ? limit : -limit;
      xi = -(ft + m.tangential_damping * slip) / m.tangential_stiffness;
    }
    spring = xi;
  }
  return {fn, ft};
}

}  // namespace

// One force evaluation over the calling thread's share, and what follows it for each body
// (`next`), chunk by chunk of bodies in id order: each chunk's pairs, then its bodies, so
// that each body's lines are loaded once per step instead of once per phase. This is exact,
// since a body's gather needs only pairs whose first body is not above it (done in its
// chunk or before), and a chunk's pairs read only bodies not below their first (not yet
// kicked or drifted). In a team, a pair with a body outside the thread's share (its first
// and last bodies' neighbours, the periodic seam's, the tracer's) is read or written by two
// threads: each thread computes such pairs first (its early pairs, EarlyPairs), says so,
// and waits for the others' before its first gather. Its own chunks then skip them. No
// other pair touches another share, so this is the only wait besides the rebuild vote.
// Every thread of the team calls it (it holds the vote's barrier); returns the vote after
// a kick-drift.
bool Simulation::force_pass(AfterForces next, std::uint64_t pass) {
  const Share share = own_share();
  const bool alone = omp_get_num_threads() == 1;
  const bool friction = model_.frictional_grains(), walls = model_.has_walls(), plate = model_.has_plate_friction();
  std::vector<ContactChange>* changed = in_step_lists_ ? &changes_[thread_index()].pairs : nullptr;
  auto compute = [&](long p, long q) {
    if (friction) pair_forces<true>(p, q);
    else pair_forces<false>(p, q);
  };
  // The chunks' pairs: those whose first body is in both of the thread's shares (all of
  // them for a thread alone), [p, the first pair of `last`), less the early runs.
  static const std::vector<std::pair<long, long>> none;
  const std::vector<std::pair<long, long>>* early = &none;
  long p, first = share.begin, last = share.end, listed_to = -1;
  long skip_until = -1;  // the first chunk's pairs below it were computed ahead (Headstart)
  const bool ends_advance = next == AfterForces::half_kick || next == AfterForces::nothing;
  if (alone) {
    p = first_pair_of(share.begin);
    if (ring_.on) {  // the runs first, as a team's early pairs: the chunks skip them
      early = &ring_.runs;
      for (std::size_t r = 0; r < ring_.runs.size(); ++r) ring_run_forces(r, friction);
    }
  } else {
    const Share pairs = pair_share();
    early = &early_pairs(share, pairs);
    for (const auto& [begin, end] : *early) compute(begin, end);
    pass_flags_[thread_index()].publish(pass);
    first = std::clamp(share.begin, pairs.begin, pairs.end);
    last = std::clamp(share.end, pairs.begin, pairs.end);
    p = first_pair_of(first);
    Headstart& h = headstarts_[thread_index()];
    if (h.pass == pass && h.from == p) skip_until = h.until;
    h.pass = 0;
    // The pair share's pairs below the body share's are all early: listed first, in order.
    if (changed) list_pair_changes(first_pair_of(pairs.begin), p, *changed);
    listed_to = first_pair_of(pairs.end, p);
  }
  std::size_t run = 0;  // the first early run not below p
  auto pairs_below = [&](long end) {
    // A chunk below the pair share (first_pair_of needs an answer not below p) has none.
    const long q = std::min(end, last) <= first ? p : first_pair_of(std::min(end, last), p);
    for_each_gap(*early, run, std::max(p, skip_until), q, compute);
    if (changed) list_pair_changes(p, q, *changed);  // early ones included: in pair order
    p = q;
  };
  bool waited = alone;
  double fastest = 0.0;
  for (long a = share.begin; a < share.end; a += pass_chunk_) {
    const long b = std::min(share.end, a + pass_chunk_);
    const long chunk_pairs_from = p;
    pairs_below(b);
    // The observables read the forces of the pass that ends an advance in pair order.
    if (ring_.on && ends_advance) copy_ring_to_pair_buffers(chunk_pairs_from, p);
    if (!waited) {  // after the first chunk's pairs: the others' early pairs are long done
      wait_for_early_pairs(pass);
      waited = true;
    }
    if (friction && walls) gather_forces<true, true, true>(a, b);
    else if (friction) gather_forces<true, false, true>(a, b);
    else if (walls) spins_stay_zero_ ? gather_forces<false, true, false>(a, b) : gather_forces<false, true, true>(a, b);
    else spins_stay_zero_ ? gather_forces<false, false, false>(a, b) : gather_forces<false, false, true>(a, b);
    add_constant_forces(a, b);
    switch (next) {
      case AfterForces::kick_drift:
        fastest = std::max(fastest, plate ? kick_drift<true, true>(a, b) : kick_drift<false, true>(a, b));
        break;
      case AfterForces::half_kick:
        if (plate) half_kick<true>(a, b); else half_kick<false>(a, b);
        break;
      case AfterForces::sampled_kick_drift:
        // The same operations as the kick-drift's (kick_body twice, then the drift), with
        // the step's state seen in between: the same bits.
        fastest = std::max(fastest, plate ? sampled_kick_drift<true>(a, b) : sampled_kick_drift<false>(a, b));
        break;
      case AfterForces::nothing: break;
    }
  }
  // Every thread waits, one with no bodies too: after this pass's waits every thread has
  // read the last pass's samples (and, on OpenMP's barrier, its rebuild_votes_), so none may
  // be overwritten.
  if (!waited) wait_for_early_pairs(pass);
  // The pair share's pairs above the body share's (all early), after the chunks': in order.
  if (changed && listed_to > p) list_pair_changes(p, listed_to, *changed);
  return (next == AfterForces::kick_drift || next == AfterForces::sampled_kick_drift) &&
         drift_vote(share, fastest, pass + 1);
}

// Every run of the thread's pair share's pairs that has a body outside its body share:
// such a pair reads or feeds another thread's bodies. Runs closer than kEarlyGap pairs are
// joined, so that the vector loop gets long runs (an early pair needs no other thread).
const std::vector<std::pair<long, long>>& Simulation::early_pairs(Share share, Share pairs) {
  EarlyPairs& e = early_pairs_[thread_index()];
  if (e.list == list_serial_ && e.share.begin == share.begin && e.share.end == share.end &&
      e.pairs.begin == pairs.begin && e.pairs.end == pairs.end)
    return e.runs;
  constexpr long kEarlyGap = 64;
  e.runs.clear();
  const std::uint32_t* first = contacts_.first.data();
  const std::uint32_t* second = contacts_.second.data();
  const long begin = first_pair_of(pairs.begin), end = first_pair_of(pairs.end, begin);
  for (long q = begin; q < end; ++q) {
    // first < second: a body is outside when the first is below or the second above.
    if (first[q] >= share.begin && second[q] < share.end) continue;
    if (!e.runs.empty() && q - e.runs.back().second < kEarlyGap) e.runs.back().second = q + 1;
    else e.runs.emplace_back(q, q + 1);
  }
  e.share = share;
  e.pairs = pairs;
  e.list = list_serial_;
  return e.runs;
}

void Simulation::wait_for_early_pairs(std::uint64_t pass) {
  const int me = omp_get_thread_num(), team = omp_get_num_threads();
  bool clock_stopped = false;
  for (int t = 0; t < team; ++t) {
    PassFlag& flag = pass_flags_[static_cast<std::size_t>(t)];
    if (t == me || flag.published(pass)) continue;
    if (!clock_stopped) {
      body_shares_.stop(me);  // waiting is not work: the balancer must not count it
      clock_stopped = true;
    }
    flag.wait(pass, team <= cpus_);  // spins only while each thread has a CPU (as TeamBarrier)
  }
  if (clock_stopped) body_shares_.start(me);
}

// The constant forces of bodies [begin, end), in the order they were added, after their
// gather; the tracer's contact force is what the gather left.
void Simulation::add_constant_forces(long begin, long end) {
  if (has_tracer_ && begin == 0 && end > 0) {
    tracer_contact_x_ = bodies_.fx[0];
    tracer_contact_y_ = bodies_.fy[0];
  }
  for (const ExternalForce& e : external_) {
    if (e.body < begin || e.body >= end) continue;
    bodies_.fx[e.body] += e.fx;
    bodies_.fy[e.body] += e.fy;
  }
}

// Bodies [begin, end), begin on a sum block: per body, its pair forces by ascending
// partner id, then walls and torque.
template <bool Friction, bool Walls, bool Spins>
[[gnu::noinline]] void Simulation::gather_forces(long begin, long end) {
  constexpr bool friction = Friction, walls = Walls;
  Bodies& b = bodies_;
  const std::uint32_t* offsets = contacts_.offsets.data();
  const std::uint32_t* incident = contacts_.incident.data();
  const double ly = model_.box_y;
  // Plain pointers, loaded once: through the vectors, the loop reloaded them from memory.
  const double* pair_fxy = ring_.on ? ring_.fxy.data() : pair_fxy_.data();
  const double* pair_ft = ring_.on ? ring_.ft.data() : pair_ft_.data();
  const double* radius = b.radius.data();
  double* force_x = b.fx.data();
  double* force_y = b.fy.data();
  double* torque_out = b.torque.data();

  double block_wall = 0.0;
  for (long i = begin; i < end; ++i) {
    const PairSum pairs = sum_pair_forces<Friction>(offsets, incident, pair_fxy, pair_ft, i);
    double fx = pairs.fx, fy = pairs.fy;
    double torque = friction ? -radius[i] * pairs.ft : 0.0;
    if (walls) {
      const double r = radius[i];
      double wall_fx = 0.0;
      const double bottom_overlap = r - b.y[i];
      const std::uint8_t was = wall_touching_[i];
      std::uint8_t now = 0;
      if (bottom_overlap > 0.0) {  // n = +e_y, t = -e_x
        now |= 1u;
        const WallForce w = wall_contact(bottom_overlap, b.vy[i], -b.vx[i] - r * b.omega[i],
                                         wall_spring_bottom_[i], model_);
        fx -= w.ft;
        fy += w.fn;
        wall_fx -= w.ft;
        torque -= r * w.ft;
      } else if (was & 1u) {  // it parted: a wall spring is nonzero only while touching
        wall_spring_bottom_[i] = 0.0;
      }
      const double top_overlap = b.y[i] + r - ly;
      if (top_overlap > 0.0) {  // n = -e_y, t = +e_x
        now |= 2u;
        const WallForce w = wall_contact(top_overlap, -b.vy[i], b.vx[i] - r * b.omega[i],
                                         wall_spring_top_[i], model_);
        fx += w.ft;
        fy -= w.fn;
        wall_fx += w.ft;
        torque -= r * w.ft;
      } else if (was & 2u) {
        wall_spring_top_[i] = 0.0;
      }
      block_wall += wall_fx;
      if ((i + 1) % kSumBlock == 0 || i + 1 == end) {
        block_wall_fx_[i / kSumBlock] = block_wall;
        block_wall = 0.0;
      }
      wall_touching_[i] = static_cast<std::uint8_t>(now | (((was ^ now) & 3u) << 2));
      if (in_step_lists_ && ((was ^ now) & 3u) != 0) {
        std::vector<ContactChange>& changed = changes_[thread_index()].walls;
        const auto body = static_cast<std::uint32_t>(i);
        if ((was ^ now) & 1u) changed.push_back({body, kBottomWall, (now & 1u) != 0});
        if ((was ^ now) & 2u) changed.push_back({body, kTopWall, (now & 2u) != 0});
      }
    }
    force_x[i] = fx;
    force_y[i] = fy;
    if (Spins) torque_out[i] = torque;  // else it is +0, as the array holds (spins_stay_zero_)
  }
}

// Bodies [begin, end): the last step's pending second half-kick when FinishPendingKick (its
// plate and momentum sums are not kept: nothing may read them before the next complete
// step or complete_kick() renews them), the first half-kick and the drift. Returns the
// grains' largest v^2 after the kick.
template <bool PlateFriction, bool FinishPendingKick>
double Simulation::kick_drift(long begin, long end) {
  Bodies& b = bodies_;
  const KickDriftArgs a = kick_drift_args();
  const long first_grain = has_tracer_ ? 1 : 0;
  double fastest = 0.0;
  long i = begin;
  if (vector_kicks()) {
    // Whole groups of eight in the vector loop; the scalar loop below takes the rest.
    const long vector_end = begin + (end - begin) / 8 * 8;
    fastest = kick_drift_avx512<PlateFriction, FinishPendingKick>(a, begin, vector_end, first_grain);
    i = vector_end;
  }
  for (; i < end; ++i) {
    const KickFactors& f = a.factors[a.kick_class[i]];
    if (FinishPendingKick) kick_body<PlateFriction>(b, i, a.h, a.plate_dv, f);
    kick_body<PlateFriction>(b, i, a.h, a.plate_dv, f);
    drift_body(b, i, a.dt, a.lx, a.ly, a.periodic_y);
    if (i >= first_grain) fastest = std::max(fastest, b.vx[i] * b.vx[i] + b.vy[i] * b.vy[i]);
  }
  return fastest;
}

KickDriftArgs Simulation::kick_drift_args() {
  Bodies& b = bodies_;
  const double h = 0.5 * model_.dt;
  return {b.x.data(), b.y.data(), b.vx.data(), b.vy.data(), b.omega.data(), b.fx.data(), b.fy.data(), b.torque.data(),
          b.image_x.data(), b.image_y.data(), kick_class_.data(), kick_factors_.data(),
          static_cast<int>(kick_factors_.size()), h, model_.dt, model_.box_x, model_.box_y,
          model_.plate_friction * model_.gravity * h,  // mu g h
          model_.y_boundary == YBoundary::periodic, !spins_stay_zero_, static_cast<long>(b.size())};
}

bool Simulation::vector_kicks() const {
  return kernel_ == PairKernel::avx512 && kick_factors_.size() <= static_cast<std::size_t>(kMaxVectorKickClasses);
}

template double Simulation::kick_drift<false, false>(long, long);  // also called from half_kick.cpp
template double Simulation::kick_drift<true, false>(long, long);

// The Verlet-skin check after the share's drift (`fastest`: its grains' largest v^2 in it).
// Returns true when some body has moved more than half the skin since the last list
// rebuild (max is exact in any order, so this never depends on threads).
bool Simulation::drift_vote(Share share, double fastest, std::uint64_t next_pass) {
  const double dt = model_.dt;
  const long first_grain = has_tracer_ ? 1 : 0;
  // Two grains closing by half the skin each could touch; so could the tracer closing by
  // its skin less a grain's half skin. Each thread votes for its own bodies (the tracer's
  // owner for the tracer) before the barrier: a rebuild after it renews the reference
  // positions, so no thread may read them once another could be rebuilding. Every thread
  // then gets the same OR of the votes (team_vote) and returns the same answer.
  const double half_skin = 0.5 * contacts_.skin();
  bool moved = false;
  // The grains' displacements are looked at only when the share's drift bound could have
  // reached half the skin: the vote is the same as a look at every step, without the
  // reference positions' 24 bytes per body on most steps. The bound is a 1% margin short
  // of half the skin, far beyond the rounding of the positions (1e-14 per step).
  // A team smaller than threads_ (OpenMP may give one) has other shares than the bounds
  // were kept for: it looks at every step, and advance() forgets its bounds afterwards.
  double& bound = drift_bounds_[thread_index()].distance;
  if (omp_get_num_threads() != threads_) bound = std::numeric_limits<double>::infinity();
  bound += dt * std::sqrt(fastest);
  if (!(bound < 0.99 * half_skin)) {
    const double worst = largest_squared_drift(std::max(share.begin, first_grain), share.end);
    moved = worst > half_skin * half_skin;
    bound = std::sqrt(worst);  // the largest displacement now: the bound starts again from it
  }
  if (has_tracer_ && share.begin == 0 && share.end > 0) {
    const double tracer_reach = contacts_.tracer_skin() - half_skin;
    moved = moved || largest_squared_drift(0, 1) > tracer_reach * tracer_reach;
  }
  prepare_headstart(headstarts_[thread_index()], next_pass);
  return team_vote(moved);
}

void Simulation::forget_drift_bounds() {
  drift_bounds_.assign(static_cast<std::size_t>(threads_), DriftBound{});
}

// One parallel region for all the steps: each thread works on its own share of the bodies,
// with barriers between the phases, which cost less than starting a team for each (about
// 1.4 against 3 us on 2 cores here). The first step starts with its first half-kick and
// drift; then each step is one pass (force_pass) that evaluates the forces and, chunk by
// chunk of bodies, goes on at once to the second half-kick and the next step's first
// half-kick and drift. A team's step has one barrier (after the rebuild vote), besides
// each thread's wait for the others' early pairs (force_pass); a list rebuild adds three.
void Simulation::advance(long steps, StepEnd end) { advance(steps, end, 0); }

void Simulation::advance(long steps, StepEnd end, long sample_every) {
  // The phases' barriers and shares bind to the innermost team: inside a caller's parallel
  // region they would bind to the caller's.
  if (omp_in_parallel()) throw std::logic_error("Simulation::advance called inside a parallel region");
  if (failed_step_) throw std::logic_error("this engine's last step failed part-way; restore a snapshot instead");
  samples_.clear();
  if (steps <= 0) return;
  if (sample_every < 0) throw std::invalid_argument("advance: sample_every must be 0 (none) or positive");
  if (sample_every > 0 && (step_ + steps) % sample_every == 0 && end != StepEnd::complete)
    throw std::logic_error("advance: a sample step that ends an advance must end it complete (StepEnd::complete)");
  reserve_headstarts();  // before any state changes: it may throw std::bad_alloc
  reserve_sample_scratch(sample_every > 0);
  pair_forces_known_ = true;
  const bool plate = model_.has_plate_friction();
  const bool first_finishes_kick = kick_pending_, complete = end == StepEnd::complete;
  // For team_vote on OpenMP's barrier: a thread OpenMP did not give votes 0.
  rebuild_votes_.assign(static_cast<std::size_t>(threads_), 0);
  in_step_lists_ = list_changes_;
  listed_from_ = step_ + 1;
  listed_steps_ = 0;
  if (list_changes_) {
    changes_.resize(static_cast<std::size_t>(threads_));
    for (ChangeList& list : changes_) list.clear();
  }
  std::exception_ptr failure;  // a throw may not leave a parallel region: carried out instead
  long failed_at = -1;         // the step (from 0) whose list rebuild threw
  int team = threads_;         // the threads OpenMP gave
  const std::uint64_t first_pass = passes_ + 1;
  passes_ += static_cast<std::uint64_t>(steps);
#pragma omp parallel num_threads(threads_)
  {
    const int thread = omp_get_thread_num();
    if (thread == 0) team = omp_get_num_threads();
    body_shares_.start(thread);
    const Share share = own_share();
    double fastest;
    if (plate) fastest = first_finishes_kick ? kick_drift<true, true>(share.begin, share.end)
                                             : kick_drift<true, false>(share.begin, share.end);
    else fastest = first_finishes_kick ? kick_drift<false, true>(share.begin, share.end)
                                       : kick_drift<false, false>(share.begin, share.end);
    bool moved = drift_vote(share, fastest, first_pass);
    for (long s = 0;; ++s) {
      // Step s has drifted.
      if (moved) {
        body_shares_.stop(thread);  // the rebuild is mostly one thread's: not a measure of speed
        rebuild_contacts_in_team(s, failure, failed_at);
        body_shares_.start(thread);
      }
      if (failure) break;  // the same on every thread: read after the rebuild's last barrier
      const bool last = s + 1 == steps;
      const long now = step_ + s + 1;
      const bool sampled = !last && sample_every > 0 && now % sample_every == 0;
      moved = force_pass(last      ? (complete ? AfterForces::half_kick : AfterForces::nothing)
                         : sampled ? AfterForces::sampled_kick_drift
                                   : AfterForces::kick_drift,
                         first_pass + static_cast<std::uint64_t>(s));
      // After the pass's vote (a barrier): every block's sums are in, and none changes
      // before this thread has published its next early pairs (every thread waits for
      // them before it kicks a body).
      if (sampled && thread == 0) record_sample(now);
      if (in_step_lists_) changes_[static_cast<std::size_t>(thread)].end_step();
      if (last) break;
    }
    body_shares_.stop(thread);  // the last pass ends without a vote
  }
  const long done = failure ? failed_at : steps;
  step_ += done;
  listed_steps_ = done;
  // A bound holds for its thread's share: not after the cuts move, nor after a smaller team.
  const bool cuts_moved = body_shares_.end_steps(done);
  if (cuts_moved) pair_shares_.fix(body_shares_.cuts());  // balancing: the pair cuts follow
  if (cuts_moved || team != threads_) forget_drift_bounds();
  if (failure) {
    // The bodies have drifted but the list may be half built: no further step, and no
    // contact changes from lists that this step did not fill.
    kick_pending_ = false;  // the failed step's kick-drift did the pending kick
    failed_step_ = true;
    in_step_lists_ = false;
    std::rethrow_exception(failure);
  }
  kick_pending_ = !complete;
  if (sample_every > 0 && step_ % sample_every == 0) samples_.push_back(sample());
}

void Simulation::run(long steps) {
  // In runs of a balancing window, so that the threads' shares can move between them.
  for (long done = 0; done < steps;) {
    const long n = std::min(steps - done, ThreadShares::kWindow);
    done += n;
    advance(n, done < steps ? StepEnd::kick_pending : StepEnd::complete);
  }
  complete_kick();
}

Share Simulation::own_share() const { return body_shares_.share(omp_get_thread_num(), omp_get_num_threads()); }
Share Simulation::pair_share() const { return pair_shares_.share(omp_get_thread_num(), omp_get_num_threads()); }

bool Simulation::team_vote(bool mine) {
  const int thread = omp_get_thread_num(), team = omp_get_num_threads();
  body_shares_.stop(thread);
  bool any;
  if (team <= cpus_) {
    // The head start is work for the balancer, unless a rebuild throws it away.
    using Clock = std::chrono::steady_clock;
    const bool timed = body_shares_.balancing();
    bool working = false;
    Clock::time_point began{};
    double worked = 0.0;
    auto stop_clock = [&] {
      if (timed) worked += std::chrono::duration<double>(Clock::now() - began).count();
    };
    Headstart& h = headstarts_[static_cast<std::size_t>(thread)];
    any = barrier_.wait_any(team, mine, [&] {
      if (!working && timed) began = Clock::now();
      working = headstart_some(h);
      if (!working) stop_clock();
      return working;
    });
    if (working) stop_clock();
    if (!any && worked > 0.0) body_shares_.add_busy(thread, worked);
    if (any) {
      undo_headstart(h);
      // The rebuild reads every pair's spring: no thread may still be in its head start
      // (the barrier can open during one) or be putting one back.
      barrier_.wait(team);
    }
  } else {
    rebuild_votes_[static_cast<std::size_t>(thread)] = mine ? 1 : 0;
#pragma omp barrier
    any = std::find(rebuild_votes_.begin(), rebuild_votes_.end(), std::uint8_t{1}) != rebuild_votes_.end();
  }
  body_shares_.start(thread);
  return any;
}

void Simulation::set_threads(int threads) {
  threads_ = threads < 1 ? 1 : threads;
  cpus_ = omp_get_num_procs();
  body_shares_.reset(static_cast<long>(bodies_.size()), threads_, load_balancing_);
  pair_shares_.reset(static_cast<long>(bodies_.size()), threads_, false);  // they follow body_shares_
  forget_drift_bounds();
  pass_flags_.resize(static_cast<std::size_t>(threads_));
  early_pairs_.resize(static_cast<std::size_t>(threads_));
  headstarts_.resize(static_cast<std::size_t>(threads_));
  search_parts_.resize(static_cast<std::size_t>(threads_));
  search_failures_.resize(static_cast<std::size_t>(threads_));
  set_up_pair_ring();
}

void Simulation::fix_thread_shares(const std::vector<long>& cuts, const std::vector<long>& pair_cuts) {
  ThreadShares bodies = body_shares_, pairs = pair_shares_;  // both checked before either changes
  bodies.fix(cuts);
  pairs.fix(pair_cuts.empty() ? cuts : pair_cuts);
  body_shares_ = std::move(bodies);
  pair_shares_ = std::move(pairs);
  load_balancing_ = false;  // until set_load_balancing(true), set_threads() included
  forget_drift_bounds();
}

void Simulation::set_pass_chunk(long blocks) {
  if (blocks < 1) throw std::invalid_argument("a force pass chunk needs at least one block of bodies");
  // More than all the bodies is all the bodies (and keeps the chunk ends from overflowing).
  pass_chunk_ = std::min(blocks, sum_blocks(static_cast<long>(bodies_.size()))) * kSumBlock;
  set_up_pair_ring();  // its slots follow the chunks
}

void Simulation::set_load_balancing(bool on) {
  load_balancing_ = on;
  body_shares_.reset(static_cast<long>(bodies_.size()), threads_, load_balancing_);
  pair_shares_.reset(static_cast<long>(bodies_.size()), threads_, false);  // they follow body_shares_
  forget_drift_bounds();
}

void Simulation::complete_kick() {
  if (!kick_pending_) return;
  if (omp_in_parallel()) throw std::logic_error("Simulation::complete_kick called inside a parallel region");
  const bool plate = model_.has_plate_friction();
#pragma omp parallel num_threads(threads_)
  {
    const Share share = own_share();
    if (plate) half_kick<true>(share.begin, share.end); else half_kick<false>(share.begin, share.end);
  }
  kick_pending_ = false;
}

void Simulation::require_complete(const char* what) const {
  if (kick_pending_)
    throw std::logic_error(std::string(what) + ": the last step left its second half-kick pending "
                           "(StepEnd::kick_pending); call complete_kick() first");
}

// Touching flags as the last force evaluation left them: they depend on positions only,
// with the same expressions as the force loop, so a restored engine reports contact
// changes exactly as the unbroken one does.
void Simulation::restore_touching_flags() {
  const Bodies& b = bodies_;
  const std::size_t pairs = contacts_.size();
  for (std::size_t k = 0; k < pairs; ++k) {
    const std::uint32_t i = contacts_.first[k], j = contacts_.second[k];
    double dx, dy;
    separation(i, j, dx, dy);
    const double reach = b.radius[i] + b.radius[j];
    contacts_.touching[k] = dx * dx + dy * dy < reach * reach;
  }
  if (model_.has_walls())
    for (std::size_t i = 0; i < b.size(); ++i)
      wall_touching_[i] = static_cast<std::uint8_t>((b.radius[i] - b.y[i] > 0.0 ? 1u : 0u) |
                                                    (b.y[i] + b.radius[i] - model_.box_y > 0.0 ? 2u : 0u));
}

// A step keeps a spring nonzero only while its contact touches: it zeroes a pair's spring
// when the pair parts, a wall's when the body leaves it, and leaves those apart alone. A
// saved run's springs hold to that (the touching tests here are the step's own), so a plain
// resume drops nothing. A state restored into a model with another wall or radius, or
// edited by hand, may carry a spring on a contact that is apart (`dragsim branch` refuses
// such changes, so only the API can): dropped here, as the contact is gone. (A
// pair loop that left it would use it if the pair touched again, and the vector loops,
// which rewrite such pairs with +0 when they share a vector with a touching pair, would
// then differ from the scalar loop.)
void Simulation::drop_springs_of_contacts_apart() {
  const std::size_t pairs = contacts_.size();
  for (std::size_t k = 0; k < pairs; ++k)
    if (!(contacts_.touching[k] & 1u)) contacts_.tangential_spring[k] = 0.0;
  if (!model_.has_walls()) return;
  for (std::size_t i = 0; i < bodies_.size(); ++i) {
    if (!(wall_touching_[i] & 1u)) wall_spring_bottom_[i] = 0.0;
    if (!(wall_touching_[i] & 2u)) wall_spring_top_[i] = 0.0;
  }
}

void Simulation::list_contact_changes(bool on) {
  list_changes_ = on;
  in_step_lists_ = false;
}

}  // namespace dragsim
