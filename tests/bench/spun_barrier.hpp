// A barrier of two threads as a counter and a generation spun on (what
// engine/team_barrier.hpp does before it sleeps): the round trip that tells how near the host
// placed the two vCPUs. Shared by barrier_latency.cpp and team_efficiency.cpp.
#pragma once

#include <atomic>

// n barriers; both threads of a team of two call it with the same count and flags.
inline void spun_barriers(int n, std::atomic<int>& count, std::atomic<int>& sense) {
  int local = 0;
  for (int i = 0; i < n; ++i) {
    local ^= 1;
    if (count.fetch_add(1, std::memory_order_acq_rel) == 1) {
      count.store(0, std::memory_order_relaxed);
      sense.store(local, std::memory_order_release);
    } else {
      while (sense.load(std::memory_order_acquire) != local) {
#if defined(__x86_64__) || defined(__i386__)
        __builtin_ia32_pause();
#endif
      }
    }
  }
}
