// Simulation::health() (engine/simulation.hpp): the run's stability scan, by the team.
#include "engine/simulation.hpp"

#include <omp.h>

#include <cmath>
#include <stdexcept>
#include <vector>

namespace dragsim {

namespace {
// One thread's part, on its own cache line.
struct alignas(64) HealthPart {
  std::uint32_t non_finite_body = StateHealth::kNone;
  std::uint32_t fastest_body = 0;
  double fastest_speed2 = 0.0;
  bool overlap_suspect = false;
};
}  // namespace

StateHealth Simulation::health(double overlap_limit) const {
  if (!(overlap_limit > 0.0)) throw std::invalid_argument("health: the overlap limit must be positive");
  if (omp_in_parallel()) throw std::logic_error("Simulation::health called inside a parallel region");
  require_complete("health");  // it reads velocities
  const Bodies& b = bodies_;
  const bool walls = model_.has_walls();
  // Bodies [begin, end) and the pairs whose first body is in [pairs_begin, pairs_end).
  auto scan = [&](Share bodies, Share pairs, HealthPart& part) {
    for (long i = bodies.begin; i < bodies.end; ++i) {
      const auto k = static_cast<std::size_t>(i);
      if (!std::isfinite(b.x[k] + b.y[k] + b.vx[k] + b.vy[k] + b.omega[k])) {
        part.non_finite_body = static_cast<std::uint32_t>(i);
        return;  // the lowest of this share: the rest is not needed
      }
      const double speed2 = b.vx[k] * b.vx[k] + b.vy[k] * b.vy[k];
      if (speed2 > part.fastest_speed2) {
        part.fastest_speed2 = speed2;
        part.fastest_body = static_cast<std::uint32_t>(i);
      }
      if (walls) part.overlap_suspect |= wall_overlap(k) > overlap_limit;  // exact, as largest_overlap()
    }
    // Suspects only: largest_overlap() measures them as it always does.
    const long first = first_pair_of(pairs.begin), last = first_pair_of(pairs.end, first);
    bool suspect = false;
    for (long q = first; q < last; ++q) {
      const std::uint32_t i = contacts_.first[static_cast<std::size_t>(q)], j = contacts_.second[static_cast<std::size_t>(q)];
      double dx, dy;
      separation(i, j, dx, dy);
      suspect |= overlap_may_exceed(b.radius[i] + b.radius[j], dx * dx + dy * dy, overlap_limit);
    }
    part.overlap_suspect |= suspect;
  };
  std::vector<HealthPart> parts;
  if (threads_ == 1) {
    parts.resize(1);
    const long n = static_cast<long>(b.size());
    scan({0, n}, {0, n}, parts[0]);
  } else {
    parts.resize(static_cast<std::size_t>(threads_));
#pragma omp parallel num_threads(threads_)
    scan(own_share(), pair_share(), parts[static_cast<std::size_t>(omp_get_thread_num())]);
  }
  // In thread order, that is in id order: the lowest id wins each tie, whatever the shares.
  StateHealth h;
  double fastest2 = 0.0;
  bool suspect = false;
  for (const HealthPart& part : parts) {
    if (part.non_finite_body != StateHealth::kNone && h.non_finite_body == StateHealth::kNone)
      h.non_finite_body = part.non_finite_body;
    if (part.fastest_speed2 > fastest2) {
      fastest2 = part.fastest_speed2;
      h.fastest_body = part.fastest_body;
    }
    suspect |= part.overlap_suspect;
  }
  h.fastest_speed = std::sqrt(fastest2);
  if (suspect && h.non_finite_body == StateHealth::kNone) {
    std::uint32_t body = 0;
    const double worst = largest_overlap(&body);
    if (worst > overlap_limit) {  // a suspect may be just within the limit
      h.overlap_exceeded = true;
      h.largest_overlap = worst;
      h.overlap_body = body;
    }
  }
  return h;
}

}  // namespace dragsim
