// A team thread's head start on its next pass, while it waits at a step's vote
// (Simulation::Headstart in engine/simulation.hpp says why and what it may touch).
#include <algorithm>
#include <cstdint>
#include <tuple>
#include <utility>

#include <omp.h>

#include "engine/early_runs.hpp"
#include "engine/simulation.hpp"

namespace dragsim {

// Calls f(pair array, its saved copy in h, its values per pair) for each pair array that a
// head start changes: springs, forces (x and y side by side; f_t only with friction:
// without it there is no pair_ft_) and flags.
template <class F>
void Simulation::for_each_saved(Headstart& h, F f) {
  f(contacts_.tangential_spring.data(), h.spring, 1);
  f(pair_fxy_.data(), h.fxy, 2);
  if (model_.frictional_grains()) f(pair_ft_.data(), h.ft, 1);
  f(contacts_.touching.data(), h.touching, 1);
}

void Simulation::prepare_headstart(Headstart& h, std::uint64_t pass) {
  const int team = omp_get_num_threads();
  if (!use_headstart_ || team == 1 || team > cpus_ || team != threads_) return;
  // The first chunk's pairs as force_pass finds them (the shares and the list are those of
  // the next pass unless the vote asks for a rebuild, and then the head start is undone).
  const Share share = own_share(), pairs = pair_share();
  h.early = &early_pairs(share, pairs);
  std::tie(h.from, h.end) = first_chunk_pairs(share, pairs);
  h.until = h.from;
  h.run = 0;
  h.pass = pass;
}

std::pair<long, long> Simulation::first_chunk_pairs(Share share, Share pairs) const {
  const long first = std::clamp(share.begin, pairs.begin, pairs.end), last = std::clamp(share.end, pairs.begin, pairs.end);
  const long chunk_end = std::min(std::min(share.end, share.begin + pass_chunk_), last);
  const long from = first_pair_of(first);
  return {from, chunk_end <= first ? from : first_pair_of(chunk_end, from)};
}

void Simulation::reserve_headstarts() {
  if (!use_headstart_ || threads_ == 1 || threads_ > cpus_) return;
  for (int t = 0; t < threads_; ++t) {
    const auto [from, end] = first_chunk_pairs(body_shares_.share(t, threads_), pair_shares_.share(t, threads_));
    const long n = end - from;
    Headstart& h = headstarts_[static_cast<std::size_t>(t)];
    if (static_cast<long>(h.spring.size()) >= std::min(n, kHeadstartMostPairs)) continue;
    // Rebuilds may add pairs; at most kHeadstartMostPairs (a longer wait is rare).
    const auto room = static_cast<std::size_t>(std::min(n + n / 4 + kHeadstartPairs, kHeadstartMostPairs));
    for_each_saved(h, [room](const auto*, auto& saved, std::size_t width) { saved.resize(room * width); });
  }
}

bool Simulation::headstart_some(Headstart& h) {
  if (h.pass == 0 || h.until >= h.end) return false;
  const long from = h.until, room = static_cast<long>(h.spring.size()) - (from - h.from);
  const long to = std::min({h.end, from + kHeadstartPairs, from + room});
  if (to <= from) return false;
  const auto at = static_cast<std::ptrdiff_t>(from - h.from);
  for_each_saved(h, [&](const auto* pairs, auto& saved, std::ptrdiff_t width) {
    std::copy(pairs + from * width, pairs + to * width, saved.begin() + at * width);
  });
  const bool friction = model_.frictional_grains();
  for_each_gap(*h.early, h.run, from, to, [&](long a, long b) {
    if (friction) pair_forces<true>(a, b);
    else pair_forces<false>(a, b);
    h.pairs += b - a;
  });
  h.until = to;
  return true;
}

void Simulation::undo_headstart(Headstart& h) {
  if (h.pass != 0 && h.until > h.from) {
    const auto n = static_cast<std::ptrdiff_t>(h.until - h.from);
    for_each_saved(h, [&](auto* pairs, const auto& saved, std::ptrdiff_t width) {
      std::copy(saved.begin(), saved.begin() + n * width, pairs + h.from * width);
    });
    ++h.undone;
  }
  h.pass = 0;
}

Simulation::HeadstartCounts Simulation::headstart_counts() const {
  HeadstartCounts c;
  for (const Headstart& h : headstarts_) {
    c.pairs += h.pairs;
    c.undone += h.undone;
  }
  return c;
}

}  // namespace dragsim
