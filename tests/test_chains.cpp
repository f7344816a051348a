// Force-chain statistics (replay/chains.hpp) on hand-built contact networks, against counts
// done by hand: coordination with and without rattlers, the rattler fraction, <|f_n|> and P(f).
#include <gtest/gtest.h>

#include <vector>

#include "replay/chains.hpp"

using dragsim::ChainContact;
using dragsim::chain_statistics;

namespace {

// Body 0 (the tracer when there is one) and grains 1..6:
//   0-1 (2.0)  0-2 (1.0)  1-2 (1.0)  2-3 (4.0)  3-4 (-0.5, a pulling dashpot)  1-3 (1.5)
// Contacts per body: 0: 2, 1: 3, 2: 3, 3: 3, 4: 1, 5: 0, 6: 0.
const std::vector<ChainContact> kNetwork = {{0, 1, 2.0, 0.1}, {0, 2, 1.0, 0.0}, {1, 2, 1.0, -0.2},
                                            {2, 3, 4.0, 0.0}, {3, 4, -0.5, 0.0}, {1, 3, 1.5, 0.3}};

}  // namespace

// Grains 1..6 have 3 + 3 + 3 + 1 + 0 + 0 = 10 contact ends (the tracer's own two ends are not
// a grain's): Z = 10/6. Rattlers (< 2 contacts): grains 4, 5, 6, so 3 of 6. The non-rattlers
// 1, 2, 3 have 9 ends: Z' = 3. <|f_n|> = (2 + 1 + 1 + 4 + 0.5 + 1.5)/6 = 10/6.
// Every value is a ratio of small integers computed in one or two operations: 1e-15 is
// round-off.
TEST(ChainStatistics, CoordinationRattlersAndMeanForceOfAHandBuiltNetworkWithATracer) {
  const auto s = chain_statistics(kNetwork, 7, true);
  EXPECT_EQ(s.contacts, 6u);
  EXPECT_NEAR(s.coordination, 10.0 / 6.0, 1e-15);
  EXPECT_NEAR(s.coordination_without_rattlers, 3.0, 1e-15);
  EXPECT_NEAR(s.rattler_fraction, 0.5, 1e-15);
  EXPECT_NEAR(s.mean_normal_force, 10.0 / 6.0, 1e-15);
}

// The same network without a tracer: body 0 is a grain with 2 contacts (not a rattler).
// Z = 12/7, Z' = (2 + 9)/4, rattlers 3 of 7. Round-off as above.
TEST(ChainStatistics, WithoutATracerBodyZeroIsAGrain) {
  const auto s = chain_statistics(kNetwork, 7, false);
  EXPECT_NEAR(s.coordination, 12.0 / 7.0, 1e-15);
  EXPECT_NEAR(s.coordination_without_rattlers, 11.0 / 4.0, 1e-15);
  EXPECT_NEAR(s.rattler_fraction, 3.0 / 7.0, 1e-15);
}

// P(f) counts |f_n|/<|f_n|> in 0.25-wide bins [k/4, (k+1)/4), the last one open from 4.75.
// 22 contacts whose |f_n| sum to 22 (all multiples of 1/16, so the sum and the mean 1 are
// exact and the bin edges fall exactly): 16 x 0.3125 (ratio 1.25 -> bin 1), 0.25 (on the
// edge -> bin 1), 0.5 (-> 2), -1.0 (|f| -> bin 4), 4.5 (-> 18), 4.75 (the open bin's edge ->
// 19), 6.0 (beyond: the open bin 19). Counts are integers: exact.
TEST(ChainStatistics, ForceHistogramBinsAndTheOpenLastBin) {
  std::vector<double> forces(16, 0.3125);
  for (double f : {0.25, 0.5, -1.0, 4.5, 4.75, 6.0}) forces.push_back(f);
  std::vector<ChainContact> chain;
  for (std::uint32_t k = 0; k < forces.size(); ++k) chain.push_back({k, k + 1, forces[k], 0.0});
  const auto s = chain_statistics(chain, forces.size() + 1, false);
  EXPECT_EQ(s.mean_normal_force, 1.0);
  std::vector<long> expected(20, 0);
  expected[1] = 17;
  expected[2] = 1;
  expected[4] = 1;
  expected[18] = 1;
  expected[19] = 2;
  EXPECT_EQ(s.force_histogram, expected);
  // A chain of 22 links over 23 grains: the two ends have one contact each (rattlers).
  EXPECT_NEAR(s.coordination, 44.0 / 23.0, 1e-15);
  EXPECT_NEAR(s.rattler_fraction, 2.0 / 23.0, 1e-15);
  EXPECT_NEAR(s.coordination_without_rattlers, 2.0, 1e-15);
}

// No contacts at all: zeros everywhere, every grain a rattler, an empty histogram.
TEST(ChainStatistics, AnEmptyNetworkIsAllRattlers) {
  const auto s = chain_statistics({}, 5, true);
  EXPECT_EQ(s.contacts, 0u);
  EXPECT_EQ(s.coordination, 0.0);
  EXPECT_EQ(s.coordination_without_rattlers, 0.0);
  EXPECT_EQ(s.rattler_fraction, 1.0);
  EXPECT_EQ(s.mean_normal_force, 0.0);
  EXPECT_EQ(s.force_histogram, std::vector<long>(20, 0));
}
