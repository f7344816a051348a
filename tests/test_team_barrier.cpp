// The engine's barrier inside a step (engine/team_barrier.hpp): no thread passes it before
// every thread of the team has arrived, what each wrote before it is what the others read
// after it, and threads that wait long enough to sleep are woken.
#include <gtest/gtest.h>
#include <omp.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "engine/team_barrier.hpp"

using namespace dragsim;

namespace {
// `rounds` rounds: each thread writes the round into its slot (plain memory, ordered only by
// the barrier), passes the barrier, checks every slot, and passes it again before the next
// round's writes. Returns the number of wrong slots seen; `late_thread` (if >= 0) arrives
// `late` after the others in every `late_every`th round, so that they go to sleep.
long wrong_reads(int team, long rounds, int late_thread = -1, long late_every = 1,
                 std::chrono::microseconds late = std::chrono::microseconds(0)) {
  TeamBarrier barrier;
  std::vector<long> slot(static_cast<std::size_t>(team) * 16, -1);  // 16 longs apart: one line each
  long wrong = 0;
#pragma omp parallel num_threads(team) reduction(+ : wrong)
  {
    const int t = omp_get_thread_num();
    const int got = omp_get_num_threads();
    for (long r = 0; r < rounds; ++r) {
      if (t == late_thread && r % late_every == 0) std::this_thread::sleep_for(late);
      slot[static_cast<std::size_t>(t) * 16] = r;
      barrier.wait(got);
      for (int u = 0; u < got; ++u) wrong += slot[static_cast<std::size_t>(u) * 16] != r;
      barrier.wait(got);
    }
  }
  return wrong;
}
}  // namespace

TEST(TeamBarrier, NoThreadPassesBeforeAllHaveWritten) {
  // 2 threads: the engine's case on this machine (a CPU each); 3 and 4: more threads than
  // CPUs here, where the waiters outlast their spins and sleep. A barrier that let one
  // thread through early would show a slot of the round before.
  EXPECT_EQ(wrong_reads(2, 100000), 0);
  EXPECT_EQ(wrong_reads(3, 400), 0);
  EXPECT_EQ(wrong_reads(4, 400), 0);
}

TEST(TeamBarrier, SleepingThreadsAreWoken) {
  // One thread 2 ms late in every fourth round: the others have spun out and sleep on the
  // generation; the last arrival must wake them (a missed wake-up hangs this test).
  const auto start = std::chrono::steady_clock::now();
  EXPECT_EQ(wrong_reads(2, 200, 1, 4, std::chrono::microseconds(2000)), 0);
  EXPECT_EQ(wrong_reads(3, 200, 0, 4, std::chrono::microseconds(2000)), 0);
  // 100 late rounds of 2 ms; far less than a second each round would take if a sleeper
  // waited for something else (a timer or another arrival) to wake it.
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 20.0);
}

TEST(TeamBarrier, EveryThreadGetsTheOrOfTheVotes) {
  // Thread t votes bit t of r / 7 in round r, so every combination of votes (none, each one
  // alone, several, all) comes in runs of 7 rounds; every thread must get the OR of the
  // round's votes. One thread is 2 ms late in every 50th round, so that the others sleep on
  // the generation and read the vote from the word that wakes them.
  for (const int team : {2, 3, 4}) {
    const long rounds = team == 2 ? 20000 : 400;
    auto votes = [](long r, int t) { return (((r / 7) >> t) & 1) != 0; };
    TeamBarrier barrier;
    long wrong = 0, none = 0, one = 0, all = 0;
#pragma omp parallel num_threads(team) reduction(+ : wrong, none, one, all)
    {
      const int t = omp_get_thread_num(), got = omp_get_num_threads();
      for (long r = 0; r < rounds; ++r) {
        if (t == got - 1 && r % 50 == 0) std::this_thread::sleep_for(std::chrono::microseconds(2000));
        int voters = 0;
        for (int u = 0; u < got; ++u) voters += votes(r, u);
        const bool any = barrier.wait_any(got, votes(r, t));
        wrong += any != (voters > 0);
        if (t == 0) {
          none += voters == 0;
          one += voters == 1;
          all += voters == got;
        }
      }
    }
    EXPECT_EQ(wrong, 0) << team << " threads";
    EXPECT_GT(none, 0) << team << " threads";
    EXPECT_GT(one, 0) << team << " threads";
    EXPECT_GT(all, 0) << team << " threads";
  }
}

TEST(TeamBarrier, TheGenerationWordAlwaysChanges) {
  // The waiters spin until the word differs from the one they saw: it must, for either vote,
  // from any word, the wrap-around of the count included; its low bit is the vote.
  static_assert(TeamBarrier::next(0xffffffffu, true) != 0xffffffffu && TeamBarrier::next(0xfffffffeu, false) != 0xfffffffeu);
  for (const unsigned g : {0u, 1u, 2u, 3u, 0x7ffffffeu, 0x7fffffffu, 0xfffffffeu, 0xffffffffu})
    for (const bool vote : {false, true}) {
      EXPECT_NE(TeamBarrier::next(g, vote), g) << g;
      EXPECT_EQ(TeamBarrier::next(g, vote) & 1u, vote ? 1u : 0u) << g;
    }
}

TEST(TeamBarrier, AWaitingThreadWorksUntilTheBarrierOpens) {
  // The engine's head start (Simulation::Headstart): a thread that waits calls idle() between
  // its looks at the barrier. Thread 1 sleeps 200 us before it arrives in every round, so
  // thread 0 waits, and its idle() has units of a few hundred ns of work: 5000 (more than the
  // wait) or 10 (fewer, after which it must still wait). Thread 0 must never pass before
  // thread 1 has arrived, must work in its waits, and must get the OR of the votes; the last
  // arrival never calls idle(). The counts of rounds allow a few in which the host kept
  // thread 0 from running for 200 us (it then arrives last and does not wait).
  for (const long units : {5000L, 10L}) {
    TeamBarrier barrier;
    long wrong = 0, worked_rounds = 0, idle_rounds_of_last = 0, early_passes = 0;
    std::atomic<long> arrived_late{0};
#pragma omp parallel num_threads(2) reduction(+ : wrong, worked_rounds, idle_rounds_of_last, early_passes)
    {
      const int t = omp_get_thread_num(), got = omp_get_num_threads();
      for (long r = 0; r < 50 && got == 2; ++r) {
        long left = units, done = 0;
        if (t == 1) {
          std::this_thread::sleep_for(std::chrono::microseconds(200));
          arrived_late.store(r + 1, std::memory_order_release);
        }
        const bool vote = t == 1 && r % 3 == 0;
        const bool any = barrier.wait_any(got, vote, [&] {
          ++done;
          if (left == 0) return false;
          --left;
          volatile double x = 1.0;
          for (int k = 0; k < 200; ++k) x = x * 1.0000001;  // a few hundred ns of work
          return true;
        });
        wrong += any != (r % 3 == 0);
        if (t == 0) {
          worked_rounds += done > 0;
          early_passes += arrived_late.load(std::memory_order_acquire) != r + 1;  // passed before thread 1 came
        } else {
          idle_rounds_of_last += done > 0;
        }
        barrier.wait(got);
      }
    }
    EXPECT_EQ(wrong, 0) << units << " units";
    EXPECT_EQ(early_passes, 0) << units << " units";
    EXPECT_GE(worked_rounds, 45) << units << " units";
    EXPECT_LE(idle_rounds_of_last, 5) << units << " units";
  }
}
