// A barrier for the engine's thread team inside a step, without a system call.
//
// libgomp's barrier wakes its waiters with a futex call every time, whether any thread
// sleeps or not: 1.1-1.2 us per barrier on this project's virtual machine, against about
// 0.04 us for a counter and a generation spun on (tests/bench/profile.md), and each step
// of a team has one (its rebuild vote). Here the last thread to arrive bumps the
// generation; the others spin on it for a while and only then sleep on it
// (std::atomic::wait, a futex), and the wake-up is a system call only when some thread
// does sleep. The acquire and release orders make every
// thread's writes before the barrier visible to every thread after it, as an OpenMP
// barrier's flush does.
#pragma once
#include <atomic>
#include <cassert>

#include "engine/spin_wait.hpp"

namespace dragsim {

class TeamBarrier {
 public:
  TeamBarrier() = default;
  // A copy is a new barrier: one is copied or moved only with its engine, outside a team.
  TeamBarrier(const TeamBarrier&) {}
  TeamBarrier& operator=(const TeamBarrier&) { return *this; }

  // The generation's word after `generation`: a count above the lowest bit, which holds the
  // barrier's vote. It always differs from the word before (also where the count wraps).
  static constexpr unsigned next(unsigned generation, bool any) { return ((generation >> 1) + 1u) << 1 | (any ? 1u : 0u); }

  // Every one of the `team` threads calls it; none returns before all have called it.
  void wait(int team) { (void)wait_any(team, false); }

  // As wait(), and returns whether any thread's `vote` was true: the same answer on every
  // thread, carried on the barrier's own lines (a vote written to a line of its own before
  // the barrier and read after it would cost each thread another transfer of that line).
  bool wait_any(int team, bool vote) { return wait_any(team, vote, [] { return false; }); }

  // As wait_any(team, vote), and a thread that has to wait calls idle() until the barrier
  // opens or idle() returns false (it has no more work), then spins as wait() does. So idle()
  // should return within a microsecond or so: the barrier may open during a call.
  template <class Idle>
  bool wait_any(int team, bool vote, Idle idle) {
    assert(team > 0 && static_cast<unsigned>(team) <= kCount);  // the count's 16 bits
    const unsigned generation = generation_.load(std::memory_order_acquire);
    const unsigned mine = 1u + (vote ? kVote : 0u);
    const unsigned now = arrived_.fetch_add(mine, std::memory_order_acq_rel) + mine;
    if ((now & kCount) == static_cast<unsigned>(team)) {
      // No thread touches the count again before it sees the new generation.
      arrived_.store(0, std::memory_order_relaxed);
      const bool any = (now & ~kCount) != 0;
      // seq_cst, not release: notify_all first loads a count of sleepers, and a release
      // store may still sit in this core's store buffer when that load runs (x86 lets a
      // later load pass an earlier store), so a thread that went to sleep on the old
      // generation in between would never be woken.
      generation_.store(next(generation, any), std::memory_order_seq_cst);
      generation_.notify_all();  // a system call only if a thread sleeps on it
      return any;
    }
    unsigned seen = generation;
    while ((seen = generation_.load(std::memory_order_acquire)) == generation && idle()) {
    }
    if (seen != generation) return (seen & 1u) != 0;
    if (!spin_until([&] { return (seen = generation_.load(std::memory_order_acquire)) != generation; }))
      while ((seen = generation_.load(std::memory_order_acquire)) == generation)
        generation_.wait(generation, std::memory_order_acquire);
    return (seen & 1u) != 0;
  }

 private:
  // The arrivals' word: the count in the low 16 bits, the true votes above them.
  static constexpr unsigned kCount = 0xffffu, kVote = 0x10000u;
  // On lines of their own: the arrivals write one, the spinning threads read the other.
  alignas(64) std::atomic<unsigned> arrived_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
};

}  // namespace dragsim
