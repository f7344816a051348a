// The threads' shares of the bodies, and how they follow the threads' speeds.
//
// Thread t owns the bodies of blocks [cut[t], cut[t + 1]), blocks of kSumBlock bodies
// (the engine balances its bodies' shares on each thread's busy time over the whole step,
// and the pair forces, by first body, follow the same cuts), so that its bodies, their
// pairs and their buffers stay in its core's cache. The bits never depend on where the
// cuts lie: every per-body and per-pair operation is computed alone, and the sums are taken
// per block and added in block order. So the cuts may move. With balancing on, each
// thread's busy time (its time in the step, its waits left out) is summed over a window
// of steps, and the cuts move half way towards shares that would have made the busy times
// equal.
// Equal shares make every barrier wait for the slowest core, and on a virtual machine one
// vCPU can run 1.5 times slower than the other for minutes at a time.
#pragma once
#include <chrono>
#include <vector>

namespace dragsim {

// Bodies per block: the unit of the shares and of the per-block sums.
constexpr long kSumBlock = 64;
inline long sum_blocks(long bodies) { return (bodies + kSumBlock - 1) / kSumBlock; }

struct Share {
  long begin, end;  // bodies [begin, end)
};

class ThreadShares {
 public:
  // Steps per balancing window: long enough to even out one step's noise, short enough
  // (a few ms) to follow a core that slows down.
  static constexpr long kWindow = 50;

  // Equal shares of `bodies` for `threads` threads (whole blocks, as even as they go).
  void reset(long bodies, int threads, bool balance);
  // Fixed cuts in blocks (cuts.front() == 0, cuts.back() == blocks, non-decreasing), with
  // balancing off: for tests, which check that the bits do not depend on them.
  void fix(const std::vector<long>& cuts);
  const std::vector<long>& cuts() const { return cuts_; }
  bool balancing() const { return balance_; }

  // Thread t's bodies. A team of another size than reset() was told (OpenMP may give fewer
  // threads) gets equal shares.
  Share share(int thread, int team) const;

  // Busy-time bookkeeping, each thread for itself, inside a step (no-ops unless balancing).
  void start(int thread);
  void stop(int thread);
  void add_busy(int thread, double seconds) { busy_[static_cast<std::size_t>(thread)].seconds += seconds; }
  // After `steps` steps (one thread, outside the parallel region): at the end of each
  // window, moves the cuts. Returns true when they moved.
  bool end_steps(long steps);

 private:
  using Clock = std::chrono::steady_clock;
  // One cache line per thread, so that the threads' clocks do not share lines.
  struct alignas(64) Busy {
    Clock::time_point since{};
    double seconds = 0.0;
  };
  long bodies_ = 0, blocks_ = 0;
  std::vector<long> cuts_;
  std::vector<Busy> busy_;
  bool balance_ = false;
  long window_steps_ = 0;
};

}  // namespace dragsim
