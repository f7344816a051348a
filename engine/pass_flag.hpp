// One team thread's word to the others that its part of something in a numbered pass is
// done (the engine: its early pairs, Simulation::force_pass), without a system call and
// without a shared line besides its own.
//
// std::atomic::notify_all on a 64-bit atomic does an atomic add on a line of the library's
// table of waiters, shared by every 64-byte-aligned atomic (TeamBarrier's too), in every
// pass. So the flag keeps its own count of sleepers on its own line, and notifies only when
// one sleeps (about one pass in 200 at 15k grains: the flags are set long before they are
// needed).
#pragma once
#include <atomic>
#include <cstdint>

#include "engine/spin_wait.hpp"

namespace dragsim {

class PassFlag {
 public:
  PassFlag() = default;
  // A copy is a new engine's, outside a team: 0, which numbers no pass.
  PassFlag(const PassFlag&) {}
  PassFlag& operator=(const PassFlag&) {
    done_.store(0, std::memory_order_relaxed);
    return *this;
  }

  // The calling thread's part of pass `pass` is done (passes are numbered from 1 up).
  void publish(std::uint64_t pass) {
    // seq_cst, not release: the sleepers are counted after the store, and a release store
    // may still sit in the store buffer when that load runs (as in TeamBarrier).
    done_.store(pass, std::memory_order_seq_cst);
    if (sleepers_.load(std::memory_order_seq_cst) != 0) done_.notify_all();
  }
  bool published(std::uint64_t pass) const { return done_.load(std::memory_order_acquire) == pass; }
  // Returns once pass `pass` is published (a flag only grows, to the waiter's pass at most).
  // Spins first while each thread has a CPU of its own (spin_until), then sleeps.
  void wait(std::uint64_t pass, bool spin) {
    if (spin && spin_until([&] { return published(pass); })) return;
    // Counted before the last look: either the publisher sees the count, or this look
    // sees its pass (both seq_cst).
    sleepers_.fetch_add(1, std::memory_order_seq_cst);
    for (std::uint64_t seen; (seen = done_.load(std::memory_order_seq_cst)) != pass;)
      done_.wait(seen, std::memory_order_acquire);
    sleepers_.fetch_sub(1, std::memory_order_relaxed);
  }

 private:
  alignas(64) std::atomic<std::uint64_t> done_{0};
  std::atomic<unsigned> sleepers_{0};  // on the flag's line: read just after the store
};

}  // namespace dragsim
