// The pair ring (Simulation::PairRing): on one thread, the pair loop's per-pair forces go to
// a ring of slots that holds two pass chunks' pairs, instead of to arrays as long as the
// list. A pass computes a chunk's pairs and then gathers the chunk's bodies, whose pairs lie
// in that chunk and the one before (a pair's second body is at most one chunk above its
// first, but for the runs below), so slot k & mask of pair k is read before pair k + mask + 1
// takes it. At 10^6 grains the arrays' lines went to DRAM and came back every step (48 B per
// pair); the ring stays in cache. The values are the same, only where they are kept moves.
#include <algorithm>
#include <cstring>

#include "engine/early_runs.hpp"
#include "engine/simulation.hpp"

namespace dragsim {

void Simulation::set_pair_ring_from(long bodies) {
  pair_ring_from_ = bodies;
  set_up_pair_ring();
}

// Decides whether the ring is on, and lays out its slots for the present list, chunk and
// thread count: called after every list build and when either of the others changes.
void Simulation::set_up_pair_ring() {
  const long n = static_cast<long>(bodies_.size());
  if (ring_.slotted) {  // back to pair indices before anything else reads them
    contacts_.build_incidence(static_cast<std::size_t>(n));
    ring_.slotted = false;
  }
  ring_.on = threads_ == 1 && n >= pair_ring_from_ && contacts_.size() > 0;
  ring_.runs.clear();
  ring_.run_slot.clear();
  if (!ring_.on) {
    ring_.fxy = {};
    ring_.ft = {};
    return;
  }
  const std::uint32_t* first = contacts_.first.data();
  const std::uint32_t* second = contacts_.second.data();
  const long pairs = static_cast<long>(contacts_.size());
  // The runs: pairs whose second body lies past the chunk after their first body's (so
  // the gather of the second reads them after the ring has moved on), joined where closer
  // than 64 pairs (the vector loop likes long runs), as the team's early runs are.
  constexpr long kRunGap = 64;
  for (long k = 0; k < pairs; ++k) {
    if (second[k] / pass_chunk_ <= first[k] / pass_chunk_ + 1) continue;
    if (!ring_.runs.empty() && k - ring_.runs.back().second < kRunGap) ring_.runs.back().second = k + 1;
    else ring_.runs.emplace_back(k, k + 1);
  }
  // The ring holds the pairs of any two chunks in a row (their first pairs' distance).
  long widest = 8;
  for (long a = 0; a < n; a += pass_chunk_) {
    const long from = first_pair_of(a), to = first_pair_of(std::min(n, a + 2 * pass_chunk_), from);
    widest = std::max(widest, to - from);
  }
  long size = 1;
  while (size < widest) size *= 2;
  ring_.mask = size - 1;
  long slot = size;
  for (const auto& [begin, end] : ring_.runs) {
    ring_.run_slot.push_back(slot);
    slot += end - begin;
  }
  ring_.fxy.assign(2 * static_cast<std::size_t>(slot), 0.0);
  if (model_.frictional_grains()) ring_.ft.assign(static_cast<std::size_t>(slot), 0.0);
  else ring_.ft = {};
  // The gather reads the slots: the incidence's pair indices become slot numbers.
  std::vector<std::uint32_t> slot_of(static_cast<std::size_t>(pairs));
  for (long k = 0; k < pairs; ++k) slot_of[static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(k & ring_.mask);
  for (std::size_t r = 0; r < ring_.runs.size(); ++r)
    for (long k = ring_.runs[r].first; k < ring_.runs[r].second; ++k)
      slot_of[static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(ring_.run_slot[r] + (k - ring_.runs[r].first));
  for (std::uint32_t& e : contacts_.incident) e = (slot_of[e >> 1] << 1) | (e & 1u);
  ring_.slotted = true;
}

// Run `run`'s pairs, into their own slots past the ring.
void Simulation::ring_run_forces(std::size_t run, bool friction) {
  const auto [begin, end] = ring_.runs[run];
  PairForceArgs a = pair_force_args();
  a.first += begin;
  a.second += begin;
  if (friction) a.spring += begin;
  a.touching += begin;
  a.incident += 2 * begin;
  a.fxy = ring_.fxy.data() + 2 * ring_.run_slot[run];
  a.ft = friction ? ring_.ft.data() + ring_.run_slot[run] : nullptr;
  a.zero_apart = true;
  if (friction) run_pair_kernel<true>(a, 0, end - begin);
  else run_pair_kernel<false>(a, 0, end - begin);
}

// Pairs [begin, end)'s forces from their slots to pair_fxy_ and pair_ft_ (a pass that ends
// an advance: what the observables read).
void Simulation::copy_ring_to_pair_buffers(long begin, long end) {
  const bool friction = model_.frictional_grains();
  std::size_t run = 0;
  auto copy = [&](long from, long to, long slot) {  // pairs [from, to) from slots slot...
    std::memcpy(pair_fxy_.data() + 2 * from, ring_.fxy.data() + 2 * slot, 2 * static_cast<std::size_t>(to - from) * sizeof(double));
    if (friction) std::memcpy(pair_ft_.data() + from, ring_.ft.data() + slot, static_cast<std::size_t>(to - from) * sizeof(double));
  };
  for_each_gap(ring_.runs, run, begin, end, [&](long from, long to) {
    for (long k = from; k < to;) {
      const long stop = std::min(to, (k | ring_.mask) + 1);
      copy(k, stop, k & ring_.mask);
      k = stop;
    }
  });
  for (std::size_t r = 0; r < ring_.runs.size(); ++r) {
    const long from = std::max(begin, ring_.runs[r].first), to = std::min(end, ring_.runs[r].second);
    if (from < to) copy(from, to, ring_.run_slot[r] + (from - ring_.runs[r].first));
  }
}

}  // namespace dragsim
