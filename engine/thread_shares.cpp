#include "engine/thread_shares.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace dragsim {

namespace {
// Equal cuts: thread t starts at block floor(blocks t / threads).
std::vector<long> equal_cuts(long blocks, int threads) {
  std::vector<long> cuts(static_cast<std::size_t>(threads) + 1);
  for (int t = 0; t <= threads; ++t) cuts[static_cast<std::size_t>(t)] = blocks * t / threads;  // as share() does
  return cuts;
}
}  // namespace

void ThreadShares::reset(long bodies, int threads, bool balance) {
  bodies_ = bodies;
  blocks_ = sum_blocks(bodies);
  cuts_ = equal_cuts(blocks_, threads);
  busy_.assign(static_cast<std::size_t>(threads), Busy{});
  balance_ = balance && threads > 1;
  window_steps_ = 0;
}

void ThreadShares::fix(const std::vector<long>& cuts) {
  if (cuts.size() != cuts_.size() || cuts.front() != 0 || cuts.back() != blocks_ ||
      !std::is_sorted(cuts.begin(), cuts.end()))
    throw std::invalid_argument("thread share cuts must run from 0 to the block count, in order, one per thread");
  cuts_ = cuts;
  balance_ = false;
}

Share ThreadShares::share(int thread, int team) const {
  long first, last;
  if (team + 1 == static_cast<int>(cuts_.size())) {
    first = cuts_[static_cast<std::size_t>(thread)];
    last = cuts_[static_cast<std::size_t>(thread) + 1];
  } else {
    first = blocks_ * thread / team;
    last = blocks_ * (thread + 1) / team;
  }
  return {std::min(bodies_, kSumBlock * first), std::min(bodies_, kSumBlock * last)};
}

void ThreadShares::start(int thread) {
  if (balance_) busy_[static_cast<std::size_t>(thread)].since = Clock::now();
}

void ThreadShares::stop(int thread) {
  if (!balance_) return;
  Busy& b = busy_[static_cast<std::size_t>(thread)];
  if (b.since == Clock::time_point{}) return;  // not started: a barrier outside a step
  add_busy(thread, std::chrono::duration<double>(Clock::now() - b.since).count());
  b.since = Clock::time_point{};
}

bool ThreadShares::end_steps(long steps) {
  if (!balance_ || (window_steps_ += steps) < kWindow) return false;
  window_steps_ = 0;
  const std::size_t threads = busy_.size();
  // Each thread's speed in blocks per busy second; the new share of each is the block
  // count in proportion to its speed, and the cuts go half way there (a damped step, so
  // that one noisy window cannot throw the shares about).
  std::vector<double> speed(threads);
  double total_speed = 0.0;
  for (std::size_t t = 0; t < threads; ++t) {
    const double blocks = static_cast<double>(cuts_[t + 1] - cuts_[t]);
    if (blocks <= 0.0 || busy_[t].seconds <= 0.0) {
      for (Busy& b : busy_) b.seconds = 0.0;
      return false;  // no measure of this thread: keep the cuts
    }
    speed[t] = blocks / busy_[t].seconds;
    total_speed += speed[t];
  }
  for (Busy& b : busy_) b.seconds = 0.0;
  std::vector<long> cuts(cuts_.size());
  double target = 0.0;
  for (std::size_t t = 0; t < threads; ++t) {
    target += static_cast<double>(blocks_) * speed[t] / total_speed;
    const double moved = 0.5 * (static_cast<double>(cuts_[t + 1]) + target);
    cuts[t + 1] = std::lround(moved);
  }
  cuts[threads] = blocks_;
  // Every thread keeps at least one block where there are enough.
  for (std::size_t t = 1; t < threads; ++t) {
    const long low = std::min(blocks_, cuts[t - 1] + 1);
    const long high = std::max(low, blocks_ - static_cast<long>(threads - t));
    cuts[t] = std::clamp(cuts[t], low, high);
  }
  const bool moved = cuts != cuts_;
  cuts_ = std::move(cuts);
  return moved;
}

}  // namespace dragsim
