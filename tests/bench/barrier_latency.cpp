// The round trip of a two-thread barrier on this machine: libgomp's and a counter with a
// generation spun on (what engine/team_barrier.hpp does before it sleeps). On this VM it
// moves with where the host puts the two vCPUs (0.03-0.05 us near, 0.17-0.19 us far), and
// the team's parallel efficiency moves with it (tests/bench/profile.md). bench.sh builds and
// runs it: g++ -O2 -fopenmp barrier_latency.cpp -o barrier_latency && ./barrier_latency
#include <omp.h>

#include <atomic>
#include <chrono>
#include <cstdio>

#include "spun_barrier.hpp"

int main() {
  const int n = 200000;
  auto t0 = std::chrono::steady_clock::now();
#pragma omp parallel num_threads(2)
  for (int i = 0; i < n; ++i) {
#pragma omp barrier
  }
  auto t1 = std::chrono::steady_clock::now();
  const double gomp = std::chrono::duration<double>(t1 - t0).count() / n * 1e6;
  std::atomic<int> count{0}, sense{0};
  t0 = std::chrono::steady_clock::now();
#pragma omp parallel num_threads(2)
  spun_barriers(n, count, sense);
  t1 = std::chrono::steady_clock::now();
  const double spin = std::chrono::duration<double>(t1 - t0).count() / n * 1e6;
  std::printf("barrier round trip, two threads: spun %.3f us, libgomp %.3f us\n", spin, gomp);
  return 0;
}
