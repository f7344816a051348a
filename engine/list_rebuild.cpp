// The contact list's rebuild as the engine does it: the skin it chooses, a step's rebuild
// by the whole team, and what a new list leaves to the engine's tables.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <exception>
#include <utility>
#include <vector>

#include <omp.h>

#include "engine/adaptive_skin.hpp"
#include "engine/simulation.hpp"

namespace dragsim {

// The largest squared displacement of bodies [begin, end) since the list was built.
double Simulation::largest_squared_drift(long begin, long end) const {
  const Bodies& b = bodies_;
  const double* x0 = contacts_.reference_x().data();
  const double* y0 = contacts_.reference_y().data();
  const std::int32_t* ix0 = contacts_.reference_image_x().data();
  const std::int32_t* iy0 = contacts_.reference_image_y().data();
  const double lx = model_.box_x, ly = model_.box_y;
  double worst = 0.0;
  for (long i = begin; i < end; ++i) {
    const double dx = (b.x[i] - x0[i]) + lx * (b.image_x[i] - ix0[i]);
    const double dy = (b.y[i] - y0[i]) + ly * (b.image_y[i] - iy0[i]);
    worst = std::max(worst, dx * dx + dy * dy);
  }
  return worst;
}

void Simulation::rebuild_contacts() {
  contacts_.rebuild(bodies_, model_, has_tracer_, list_skin(false));
  after_list_rebuild();
}

// A step's rebuild by the whole team (every thread calls it): the cells on one thread, the
// search for pairs split among the threads by ranges of first bodies (about three quarters
// of a rebuild's time on one thread), the rest on one thread. The same list as one
// thread's ContactList::rebuild. A throw on any thread ends in `failure` (the same on every
// thread when this returns).
void Simulation::rebuild_contacts_in_team(long s, std::exception_ptr& failure, long& failed_at) {
  const int thread = omp_get_thread_num(), team = omp_get_num_threads();
  const auto n = bodies_.size();
  auto bodies_of = [&](int t) {  // thread t's first bodies in the search
    return std::pair{static_cast<std::uint32_t>(n * static_cast<std::size_t>(t) / static_cast<std::size_t>(team)),
                     static_cast<std::uint32_t>(n * static_cast<std::size_t>(t + 1) / static_cast<std::size_t>(team))};
  };
  // The serial parts on the team's first thread, which is the program's: its allocations
  // come from the main heap, which keeps freed pages. Another thread's heap hands them back,
  // and faulting them in again made that thread's search a third slower.
  if (thread == 0) {
    try {
      step_now_ = step_ + s + 1;  // this step's drift is done: the state after it
      contacts_.begin_rebuild(bodies_, model_, has_tracer_, list_skin(true));
      for (int t = 0; t < team; ++t) {
        const auto [begin, end] = bodies_of(t);
        contacts_.reserve_search(search_parts_[static_cast<std::size_t>(t)], begin, end);
      }
    } catch (...) {
      failure = std::current_exception();
      failed_at = s;
    }
  }
#pragma omp barrier
  if (!failure) {
    const auto t = static_cast<std::size_t>(thread);
    search_failures_[t] = nullptr;
    try {
      const auto [begin, end] = bodies_of(thread);
      contacts_.search(bodies_, model_, begin, end, search_parts_[t]);
    } catch (...) {
      search_failures_[t] = std::current_exception();
    }
  }
#pragma omp barrier
  if (thread == 0 && !failure) {
    try {
      for (int t = 0; t < team && !failure; ++t) failure = search_failures_[static_cast<std::size_t>(t)];
      if (failure) std::rethrow_exception(failure);
      std::vector<ContactList::SearchPart*> parts;
      for (int t = 0; t < team; ++t) parts.push_back(&search_parts_[static_cast<std::size_t>(t)]);
      contacts_.end_rebuild(bodies_, parts);
      after_list_rebuild();
    } catch (...) {
      failure = std::current_exception();
      failed_at = s;
    }
  }
#pragma omp barrier
}

double Simulation::list_skin(bool after_drift) const {
  double skin = model_.skin;
  if (model_.adaptive_skin && after_drift) {
    // The largest grain drift per step since the last build chooses the next skin.
    const double worst = largest_squared_drift(has_tracer_ ? 1 : 0, static_cast<long>(bodies_.size()));
    const long steps = std::max(1L, step_now_ - built_at_step_);
    skin = adaptive_skin(model_.skin, std::sqrt(worst) / static_cast<double>(steps));
    // Never so wide that the cell grid could not be built (a box that runs at run.skin must
    // not fail later at a wider one).
    const double widest = contacts_.widest_skin(model_);
    if (skin > widest) skin = std::max(model_.skin, widest);
  }
  return skin;
}

// What a rebuild of the list leaves to the engine: the new pairs' tables and force buffers.
// A rebuild renumbers the pairs, so the per-pair force buffers start again from +0: the
// force loop writes a buffer only while its pair touches or as it parts.
void Simulation::after_list_rebuild() {
  ++list_serial_;  // every thread's early pairs are found again
  {
    const std::uint32_t* first = contacts_.first.data();
    const long pairs = static_cast<long>(contacts_.size()), n = static_cast<long>(bodies_.size());
    block_first_pair_.resize(static_cast<std::size_t>(sum_blocks(n)) + 1);
    long q = 0;
    for (std::size_t b = 0; b < block_first_pair_.size(); ++b) {
      const auto id = static_cast<std::uint32_t>(std::min(n, static_cast<long>(b) * kSumBlock));
      while (q < pairs && first[q] < id) ++q;
      block_first_pair_[b] = q;
    }
  }
  built_at_step_ = step_now_;
  for (DriftBound& d : drift_bounds_) d.distance = 0.0;  // every body is at its reference
  const std::size_t pairs = contacts_.size();
  pair_fxy_.assign(2 * pairs, 0.0);
  if (model_.frictional_grains()) pair_ft_.assign(pairs, 0.0);
  ring_ = PairRing{};  // the new list's incidence holds pair indices: the old ring is gone
  set_up_pair_ring();
}

}  // namespace dragsim
