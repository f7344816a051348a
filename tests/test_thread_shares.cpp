// The threads' shares (engine/thread_shares.hpp): equal to start with, moved towards the
// threads' speeds by balancing, and never a cause of different bits (test_determinism
// checks the last one on whole runs).
#include <gtest/gtest.h>

#include <stdexcept>
#include <vector>

#include "engine/thread_shares.hpp"

using namespace dragsim;

namespace {
// Ends one balancing window in which thread t was busy for seconds[t].
bool end_window(ThreadShares& shares, const std::vector<double>& seconds) {
  bool moved = false;
  for (long s = 0; s < ThreadShares::kWindow; ++s) {
    for (std::size_t t = 0; t < seconds.size(); ++t)
      shares.add_busy(static_cast<int>(t), seconds[t] / ThreadShares::kWindow);
    moved = shares.end_steps(1);
  }
  return moved;
}
}  // namespace

TEST(ThreadShares, StartEqualInWholeBlocks) {
  ThreadShares shares;
  shares.reset(1000, 3, true);  // 16 blocks, the last one partial
  EXPECT_EQ(shares.cuts(), (std::vector<long>{0, 5, 10, 16}));
  EXPECT_EQ(shares.share(0, 3).begin, 0);
  EXPECT_EQ(shares.share(0, 3).end, 320);
  EXPECT_EQ(shares.share(2, 3).begin, 640);
  EXPECT_EQ(shares.share(2, 3).end, 1000);  // the partial block ends at the last body
  // A team of another size than asked for gets equal shares of its own.
  EXPECT_EQ(shares.share(0, 1).end, 1000);
  EXPECT_EQ(shares.share(1, 2).begin, 512);
}

TEST(ThreadShares, BalancingMovesHalfWayTowardsEqualBusyTimes) {
  ThreadShares shares;
  shares.reset(64 * 120, 2, true);
  EXPECT_EQ(shares.cuts(), (std::vector<long>{0, 60, 120}));
  // Thread 1 took twice as long for the same blocks: the even split is 80 / 40, and the
  // cut goes half way, to 70. Windows with equal speeds then keep closing the gap.
  EXPECT_TRUE(end_window(shares, {1.0, 2.0}));
  EXPECT_EQ(shares.cuts(), (std::vector<long>{0, 70, 120}));
  // Speeds 70 / 1.75 = 40 and 50 / 2.5 = 20 blocks per second: target 80, half way 75.
  EXPECT_TRUE(end_window(shares, {1.75, 2.5}));
  EXPECT_EQ(shares.cuts(), (std::vector<long>{0, 75, 120}));
  // Equal busy times: the cuts stay.
  EXPECT_FALSE(end_window(shares, {1.0, 1.0}));
  EXPECT_EQ(shares.cuts(), (std::vector<long>{0, 75, 120}));
}

TEST(ThreadShares, EveryThreadKeepsABlock) {
  ThreadShares shares;
  shares.reset(64 * 10, 3, true);
  for (int w = 0; w < 20; ++w) end_window(shares, {1.0, 1000.0, 1000.0});
  const std::vector<long>& c = shares.cuts();
  EXPECT_EQ(c.front(), 0);
  EXPECT_EQ(c.back(), 10);
  for (std::size_t t = 0; t + 1 < c.size(); ++t) EXPECT_GE(c[t + 1] - c[t], 1) << "thread " << t;
}

TEST(ThreadShares, NoBalancingForOneThreadOrFixedCuts) {
  ThreadShares one;
  one.reset(6400, 1, true);
  EXPECT_FALSE(one.balancing());
  ThreadShares fixed;
  fixed.reset(6400, 2, true);
  fixed.fix({0, 7, 100});
  EXPECT_FALSE(fixed.balancing());
  EXPECT_FALSE(end_window(fixed, {1.0, 5.0}));
  EXPECT_EQ(fixed.cuts(), (std::vector<long>{0, 7, 100}));
  EXPECT_THROW(fixed.fix({0, 50}), std::invalid_argument);       // one cut short
  EXPECT_THROW(fixed.fix({0, 60, 50}), std::invalid_argument);   // out of order
  EXPECT_THROW(fixed.fix({0, 50, 101}), std::invalid_argument);  // past the last block
}

TEST(ThreadShares, ATimerStoppedOutsideAStepAddsNothing) {
  ThreadShares shares;
  shares.reset(64 * 10, 2, true);
  shares.stop(0);  // a barrier outside a step: never started
  shares.start(1);
  shares.stop(1);
  shares.stop(1);  // stopped twice: counted once
  for (long s = 0; s + 1 < ThreadShares::kWindow; ++s) EXPECT_FALSE(shares.end_steps(1));
  // Thread 0 measured nothing: no measure, so the cuts stay.
  EXPECT_FALSE(shares.end_steps(1));
  EXPECT_EQ(shares.cuts(), (std::vector<long>{0, 5, 10}));
}
