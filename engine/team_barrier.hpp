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

#include "engine/spin_wait.hpp"

namespace dragsim {

class TeamBarrier {
 public:
  TeamBarrier() = default;
  // A copy is a new barrier: one is copied or moved only with its engine, outside a team.
  TeamBarrier(const TeamBarrier&) {}
  TeamBarrier& operator=(const TeamBarrier&) { return *this; }

  // Every one of the `team` threads calls it; none returns before all have called it.
  void wait(int team) {
    const unsigned generation = generation_.load(std::memory_order_acquire);
    if (arrived_.fetch_add(1, std::memory_order_acq_rel) + 1 == static_cast<unsigned>(team)) {
      // No thread touches the count again before it sees the new generation.
      arrived_.store(0, std::memory_order_relaxed);
      // seq_cst, not release: notify_all first loads a count of sleepers, and a release
      // store may still sit in this core's store buffer when that load runs (x86 lets a
      // later load pass an earlier store), so a thread that went to sleep on the old
      // generation in between would never be woken.
      generation_.store(generation + 1, std::memory_order_seq_cst);
      generation_.notify_all();  // a system call only if a thread sleeps on it
      return;
    }
    if (spin_until([&] { return generation_.load(std::memory_order_acquire) != generation; })) return;
    while (generation_.load(std::memory_order_acquire) == generation) generation_.wait(generation, std::memory_order_acquire);
  }

 private:
  // On lines of their own: the arrivals write one, the spinning threads read the other.
  alignas(64) std::atomic<unsigned> arrived_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
};

}  // namespace dragsim
