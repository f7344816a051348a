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
// thread count: called after every list build and when either of the others changes. A
// throw (of an allocation) leaves the ring off and the incidence holding pair indices, or
// (from its rebuild to pair indices) the ring as it was.
void Simulation::set_up_pair_ring() {
  const long n = static_cast<long>(bodies_.size());
  // Back to pair indices before anything else reads them (a throw leaves the ring as it was).
  if (ring_.on) contacts_.build_incidence(static_cast<std::size_t>(n), true);
  ring_ = PairRing{};
  if (!(threads_ == 1 && n >= pair_ring_from_ && contacts_.size() > 0)) return;
  PairRing ring;  // built aside; moved in when nothing more can throw
  const std::uint32_t* first = contacts_.first.data();
  const std::uint32_t* second = contacts_.second.data();
  // The runs: pairs whose second body lies past the chunk after their first body's (so the
  // gather of the second reads them after the ring has moved on), joined where closer than
  // 64 pairs (the vector loop likes long runs), as a team's early runs are. And the ring's
  // size: it holds the pairs of any two chunks in a row.
  constexpr long kRunGap = 64;
  long widest = 8;
  for (long a = 0; a < n; a += pass_chunk_) {
    const long from = first_pair_of(a), to = first_pair_of(std::min(n, a + pass_chunk_), from);
    widest = std::max(widest, first_pair_of(std::min(n, a + 2 * pass_chunk_), to) - from);
    const auto past = static_cast<std::uint32_t>(std::min(n, a + 2 * pass_chunk_));
    for (long k = from; k < to; ++k) {
      if (second[k] < past) continue;
      if (!ring.runs.empty() && k - ring.runs.back().second < kRunGap) ring.runs.back().second = k + 1;
      else ring.runs.emplace_back(k, k + 1);
    }
  }
  long size = 1;
  while (size < widest) size *= 2;
  ring.mask = size - 1;
  long slot = size;
  for (const auto& [begin, end] : ring.runs) {
    ring.run_slot.push_back(slot);
    slot += end - begin;
  }
  ring.fxy.assign(2 * static_cast<std::size_t>(slot), 0.0);
  if (model_.frictional_grains()) ring.ft.assign(static_cast<std::size_t>(slot), 0.0);
  // The gather reads the slots: each incidence entry's pair index becomes its slot. The
  // runs' pairs are few: their entries are found among their two bodies' entries first,
  // then every entry takes k & mask, then the runs' entries their own slots.
  const std::uint32_t* offsets = contacts_.offsets.data();
  std::uint32_t* incident = contacts_.incident.data();
  std::vector<std::pair<std::uint32_t, std::uint32_t>> run_entries;  // (entry, its value)
  for (std::size_t r = 0; r < ring.runs.size(); ++r)
    for (long k = ring.runs[r].first; k < ring.runs[r].second; ++k) {
      const auto value = static_cast<std::uint32_t>(ring.run_slot[r] + (k - ring.runs[r].first)) << 1;
      for (const std::uint32_t sign : {0u, 1u}) {
        const std::uint32_t body = sign == 0u ? first[k] : second[k];
        for (std::uint32_t e = offsets[body]; e < offsets[body + 1]; ++e)
          if (incident[e] == ((static_cast<std::uint32_t>(k) << 1) | sign)) run_entries.emplace_back(e, value | sign);
      }
    }
  // Nothing below throws.
  const auto keep = static_cast<std::uint32_t>((ring.mask << 1) | 1);  // (k & mask) << 1, and the sign
  for (std::size_t e = 0; e < contacts_.incident.size(); ++e) incident[e] &= keep;
  for (const auto& [e, value] : run_entries) incident[e] = value;
  ring.on = true;
  ring_ = std::move(ring);
}

// Pair k of a near slot of body `body`'s incidence (the inverse of the slots, for the
// observables): the pairs of a body that are not a run's lie among the pairs of its chunk
// and the one before, fewer than the ring's slots, so one k below the first pair past
// `body`'s own has that slot.
long Simulation::ring_pair_of(std::uint32_t body, std::uint32_t slot) const {
  const long size = ring_.mask + 1;
  if (slot >= static_cast<std::uint32_t>(size)) {
    const auto r = static_cast<std::size_t>(
        std::upper_bound(ring_.run_slot.begin(), ring_.run_slot.end(), static_cast<long>(slot)) - ring_.run_slot.begin() - 1);
    return ring_.runs[r].first + (static_cast<long>(slot) - ring_.run_slot[r]);
  }
  const long past = first_pair_of(static_cast<long>(body) + 1);
  const long low = past - size;  // k in [low, past) with k & mask == slot
  return low + ((static_cast<long>(slot) - low) & ring_.mask);
}

// The pair loop's arguments for pairs from `from` on, seen from it (their pair k is the
// loop's k - from, so that no pointer is formed outside an array), with their forces to
// slots `slot` on.
PairForceArgs Simulation::ring_args(PairForceArgs a, long from, long slot, bool friction) {
  a.first += from;
  a.second += from;
  if (friction) a.spring += from;
  a.touching += from;
  a.incident += 2 * from;
  a.fxy = ring_.fxy.data() + 2 * slot;
  a.ft = friction ? ring_.ft.data() + slot : nullptr;
  a.zero_apart = true;
  return a;
}

// Run `run`'s pairs, into their own slots past the ring.
void Simulation::ring_run_forces(std::size_t run, bool friction) {
  const auto [begin, end] = ring_.runs[run];
  const PairForceArgs a = ring_args(pair_force_args(), begin, ring_.run_slot[static_cast<std::size_t>(run)], friction);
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
