// The adaptive Verlet skin: the rule (engine/adaptive_skin.hpp) against its closed form, its
// bounds, and in the engine, that a still bed keeps the smallest skin and a fast one widens
// it. That the bits never depend on the skin is Determinism.VerletSkinNeverChangesTheTrajectory;
// that every needed rebuild happens with it is
// Determinism.ListRebuildsExactlyWhenADisplacementPassesHalfTheSkin.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "checkpoint/scenario.hpp"
#include "engine/adaptive_skin.hpp"
#include "engine/simulation.hpp"
#include "tests/ci_scene.hpp"
#include "tools/src/scene_setup.hpp"

using namespace dragsim;

TEST(AdaptiveSkin, IsTheLeastCostSkinWithinItsBounds) {
  // s = sqrt(2 R u / a): with R = 15 steps and a = 0.6 per d, a drift of 6e-4 d per step gives
  // sqrt(0.03) = 0.1732. Exact to rounding: one product, one quotient and one square root.
  EXPECT_NEAR(adaptive_skin(0.1, 6e-4), std::sqrt(2.0 * 15.0 * 6e-4 / 0.6), 1e-15);
  EXPECT_NEAR(adaptive_skin(0.1, 6e-4), 0.17320508, 1e-8);
  // The cost c (1 + a s) + R u / (s / 2) is least there: a little either way costs more.
  const double u = 6e-4, s = adaptive_skin(0.1, u);
  const auto cost = [&](double skin) { return 1.0 + kStepCostPerSkin * skin + kRebuildCostInSteps * u / (0.5 * skin); };
  EXPECT_LT(cost(s), cost(0.9 * s));
  EXPECT_LT(cost(s), cost(1.1 * s));
  // Bounds: never below the smallest (a still bed), never above five times it.
  EXPECT_EQ(adaptive_skin(0.1, 0.0), 0.1);
  EXPECT_EQ(adaptive_skin(0.1, 1e-9), 0.1);
  EXPECT_EQ(adaptive_skin(0.1, 1.0), 0.5);
  EXPECT_EQ(adaptive_skin(0.1, std::numeric_limits<double>::quiet_NaN()), 0.1);
  EXPECT_EQ(adaptive_skin(0.1, std::numeric_limits<double>::infinity()), 0.5);
}

namespace {
// The skins the engine chose over a run of the small CI scene (one list per rebuild).
struct Skins {
  double smallest = INFINITY, largest = 0.0;
  long rebuilds = 0;
};
Skins skins_of(const std::vector<std::string>& overrides, long steps) {
  const Scenario s = dragsim_test::ci_scenario(overrides);
  const SceneSetup setup = build_scene(s, "");
  Simulation sim(s.model(), setup.bodies, setup.has_tracer, 1);
  Skins k;
  const long first = sim.contacts().rebuild_count();
  for (long i = 0; i < steps; ++i) {
    sim.step();
    k.smallest = std::min(k.smallest, sim.contacts().skin());
    k.largest = std::max(k.largest, sim.contacts().skin());
  }
  k.rebuilds = sim.contacts().rebuild_count() - first;
  return k;
}
}  // namespace

TEST(AdaptiveSkin, ASlowBedKeepsTheSmallestSkinAndAFastOneWidensIt) {
  // A slow pull (F_ex = 0.2 on this small bed): the grains drift less than 5e-5 d per
  // step, below which the rule's skin, sqrt(50 u), is under run.skin = 0.05; the list is
  // rebuilt (twice in 3000 steps here), and each time at run.skin.
  const Skins slow = skins_of({"tracer.force=0.2", "run.skin=0.05"}, 3000);
  EXPECT_GE(slow.rebuilds, 1);
  EXPECT_EQ(slow.smallest, 0.05);
  EXPECT_EQ(slow.largest, 0.05);
  // A hard pull (F_ex = 20) stirs the bed: after its first rebuild the skin is wider, and
  // within the bounds.
  const Skins fast = skins_of({"tracer.force=20", "run.skin=0.05"}, 1500);
  EXPECT_GT(fast.rebuilds, 3);
  EXPECT_GT(fast.largest, 0.05);
  EXPECT_LE(fast.largest, kLargestSkinFactor * 0.05);
  // Fixed: never moves.
  const Skins fixed = skins_of({"tracer.force=20", "run.skin=0.05", "run.adaptive_skin=false"}, 1500);
  EXPECT_EQ(fixed.smallest, 0.05);
  EXPECT_EQ(fixed.largest, 0.05);
  // The wider skin means fewer rebuilds for the same run (the grains trigger them here; the
  // tracer's margin, 1 - s / 2, narrows as s widens, so this is a property of this scene).
  EXPECT_LT(fast.rebuilds, fixed.rebuilds);
}
