// Simulation::health(), the run's stability scan (engine/state_health.hpp), against a plain
// one-thread scan written here: the same answer at 1 to 3 threads and any shares, the lowest
// id on ties, and an overlap test that never misses a contact over the limit although it
// takes no square root for the others.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "checkpoint/scenario.hpp"
#include "engine/simulation.hpp"
#include "tests/ci_scene.hpp"
#include "tools/src/scene_setup.hpp"

using namespace dragsim;

namespace {

// The small CI scene (about 800 grains, a D = 6 tracer), stepped 200 steps: a state with
// contacts everywhere, its tracer moving. With walls or periodic in y.
EngineState stepped_state(const std::string& y_boundary, Model& model, bool& has_tracer) {
  const Scenario s = dragsim_test::ci_scenario({"tracer.force=0.5", "box.y_boundary=" + y_boundary});
  const SceneSetup setup = build_scene(s, "");
  model = s.model();
  has_tracer = setup.has_tracer;
  Simulation sim(model, setup.bodies, setup.has_tracer);
  sim.run(200);
  return sim.snapshot();
}

// What stability_problem scanned before health(): every body in id order, then every pair.
StateHealth plain_scan(const Simulation& sim, double limit) {
  const Bodies& b = sim.bodies();
  StateHealth h;
  double fastest2 = 0.0;
  for (std::uint32_t i = 0; i < b.size(); ++i) {
    if (!std::isfinite(b.x[i] + b.y[i] + b.vx[i] + b.vy[i] + b.omega[i])) {
      h.non_finite_body = i;
      return h;
    }
    const double speed2 = b.vx[i] * b.vx[i] + b.vy[i] * b.vy[i];
    if (speed2 > fastest2) {
      fastest2 = speed2;
      h.fastest_body = i;
    }
  }
  h.fastest_speed = std::sqrt(fastest2);
  std::uint32_t body = 0;
  const double worst = sim.largest_overlap(&body);
  h.overlap_exceeded = worst > limit;
  if (h.overlap_exceeded) {
    h.largest_overlap = worst;
    h.overlap_body = body;
  }
  return h;
}

::testing::AssertionResult same_health(const StateHealth& a, const StateHealth& b) {
  if (a.non_finite_body != b.non_finite_body)
    return ::testing::AssertionFailure() << "non-finite body " << a.non_finite_body << " against " << b.non_finite_body;
  if (a.non_finite_body != StateHealth::kNone) return ::testing::AssertionSuccess();  // nothing else is asked then
  if (a.fastest_speed != b.fastest_speed || a.fastest_body != b.fastest_body)
    return ::testing::AssertionFailure() << "fastest " << a.fastest_body << " at " << a.fastest_speed << " against "
                                         << b.fastest_body << " at " << b.fastest_speed;
  if (a.overlap_exceeded != b.overlap_exceeded || a.largest_overlap != b.largest_overlap || a.overlap_body != b.overlap_body)
    return ::testing::AssertionFailure() << "overlap " << a.overlap_exceeded << " " << a.largest_overlap << " (body "
                                         << a.overlap_body << ") against " << b.overlap_exceeded << " " << b.largest_overlap
                                         << " (body " << b.overlap_body << ")";
  return ::testing::AssertionSuccess();
}

// Every thread count and a few shares, each against the plain scan of the same state.
void expect_health_everywhere(const Model& model, const EngineState& state, bool has_tracer, double limit,
                              const std::string& what) {
  const Simulation one = Simulation::restore(model, state, has_tracer, 1);
  const StateHealth expected = plain_scan(one, limit);
  EXPECT_TRUE(same_health(one.health(limit), expected)) << what << ", one thread";
  const long blocks = sum_blocks(static_cast<long>(state.bodies.size()));
  const std::vector<std::vector<long>> cuts = {
      {0, blocks / 2, blocks}, {0, 1, blocks}, {0, blocks, blocks}, {0, blocks / 3, 2 * blocks / 3, blocks}, {0, 0, 1, blocks}};
  for (const auto& c : cuts) {
    Simulation team = Simulation::restore(model, state, has_tracer, static_cast<int>(c.size()) - 1);
    team.fix_thread_shares(c, c.size() == 3 ? std::vector<long>{0, blocks - 1, blocks} : std::vector<long>{});
    EXPECT_TRUE(same_health(team.health(limit), expected)) << what << ", " << c.size() - 1 << " threads, cut " << c[1];
  }
}

}  // namespace

TEST(StateHealth, AHealthyStateReadsAsTheOneThreadScanReadsIt) {
  for (const char* y : {"walls", "periodic"}) {
    Model model;
    bool tracer = false;
    const EngineState state = stepped_state(y, model, tracer);
    expect_health_everywhere(model, state, tracer, 0.5, std::string(y) + ", limit 0.5 d");
    // Just over the largest overlap some pairs are suspects, yet nothing is reported.
    {
      const Simulation one = Simulation::restore(model, state, tracer, 1);
      const StateHealth h = one.health(one.largest_overlap() * (1 + 1e-12));
      EXPECT_FALSE(h.overlap_exceeded);
      EXPECT_EQ(h.largest_overlap, 0.0);
      EXPECT_EQ(h.overlap_body, 0u);
    }
    // A limit under the scene's own overlaps: the overlap is measured and exceeded.
    const Simulation one = Simulation::restore(model, state, tracer, 1);
    const double worst = one.largest_overlap();
    ASSERT_GT(worst, 0.0) << y;
    EXPECT_TRUE(one.health(0.5 * worst).overlap_exceeded) << y;
    expect_health_everywhere(model, state, tracer, 0.5 * worst, std::string(y) + ", half the largest overlap");
  }
}

// At the largest overlap L itself the answer must flip exactly where L > limit does: the
// limit one ulp under L is exceeded, L and one ulp over are not. The square-root-free test
// may miss none of them.
TEST(StateHealth, TheOverlapTestFlipsAtTheLargestOverlapToTheUlp) {
  for (const char* y : {"walls", "periodic"}) {
    Model model;
    bool tracer = false;
    const EngineState state = stepped_state(y, model, tracer);
    const Simulation one = Simulation::restore(model, state, tracer, 1);
    std::uint32_t body = 0;
    const double worst = one.largest_overlap(&body);
    const double below = std::nextafter(worst, 0.0), above = std::nextafter(worst, 1.0);
    for (int threads : {1, 2, 3}) {
      const Simulation sim = Simulation::restore(model, state, tracer, threads);
      const StateHealth under = sim.health(below);
      EXPECT_TRUE(under.overlap_exceeded) << y << ", " << threads << " threads";
      EXPECT_EQ(under.largest_overlap, worst);
      EXPECT_EQ(under.overlap_body, body);
      EXPECT_FALSE(sim.health(worst).overlap_exceeded) << y << ", " << threads << " threads";
      EXPECT_FALSE(sim.health(above).overlap_exceeded) << y << ", " << threads << " threads";
    }
    // One contact alone over the limit: every share must scan its pairs, wherever they are cut.
    expect_health_everywhere(model, state, tracer, below, std::string(y) + ", one ulp under the largest overlap");
    expect_health_everywhere(model, state, tracer, worst, std::string(y) + ", at the largest overlap");
  }
}

// The square-root-free test against r_sum - sqrt(d2) > limit itself, at limits one ulp under
// the overlap (where round-off decides), over a million random pairs of the scenes' sizes.
TEST(StateHealth, TheSuspectTestMissesNoPairOverTheLimit) {
  std::uint64_t state = 12345;
  auto uniform = [&] {  // [0, 1), the same on every machine
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * 0x1.0p-53;
  };
  long exceeding = 0;
  for (int k = 0; k < 1000000; ++k) {
    const double r_sum = 0.5 + 5.5 * uniform();      // two small grains to a grain and a D = 10 tracer
    const double d = r_sum * (1.0 - 0.6 * uniform());  // overlaps up to 0.6 r_sum
    const double angle = 6.283185307179586 * uniform();
    const double dx = d * std::cos(angle), dy = d * std::sin(angle);
    const double d2 = dx * dx + dy * dy;  // as the scan computes it: sqrt(d2) rounds
    const double overlap = r_sum - std::sqrt(d2);
    if (!(overlap > 0.0)) continue;
    for (const double limit : {std::nextafter(overlap, 0.0), overlap, std::nextafter(overlap, 1.0), 0.5 * overlap}) {
      if (!(limit > 0.0)) continue;
      const bool exceeds = overlap > limit;
      exceeding += exceeds;
      if (exceeds) {
        ASSERT_TRUE(overlap_may_exceed(r_sum, d2, limit)) << "r_sum " << r_sum << " d2 " << d2 << " limit " << limit;
      }
    }
  }
  EXPECT_GT(exceeding, 1000000);  // the one-ulp-under limits and the half ones, nearly all
  // Clearly apart or clearly within the limit: not a suspect.
  EXPECT_FALSE(overlap_may_exceed(1.0, 1.0, 0.5));   // touching, no overlap
  EXPECT_FALSE(overlap_may_exceed(1.0, 0.0, 1.0));   // the whole r_sum is not over r_sum
  EXPECT_FALSE(overlap_may_exceed(1.0, 0.36, 0.5));  // overlap 0.4
  EXPECT_TRUE(overlap_may_exceed(1.0, 0.16, 0.5));   // overlap 0.6
}

// A wall overlap over the limit is found too (walls only): the lowest grain pushed 0.1 r
// further into the floor than half its radius allows. Moving it straight down parts it
// from its neighbours, so the wall alone exceeds the limit.
TEST(StateHealth, AGrainPushedIntoTheFloorExceedsTheLimit) {
  Model model;
  bool tracer = false;
  EngineState state = stepped_state("walls", model, tracer);
  std::size_t grain = tracer ? 1 : 0;
  for (std::size_t i = grain; i < state.bodies.size(); ++i)
    if (state.bodies.y[i] - state.bodies.radius[i] < state.bodies.y[grain] - state.bodies.radius[grain]) grain = i;
  const double r = state.bodies.radius[grain];
  const double limit = 0.5 * r;
  {
    const Simulation before = Simulation::restore(model, state, tracer, 1);
    ASSERT_LT(before.largest_overlap(), 0.5 * limit) << "the scene's own overlaps must be well under the limit";
  }
  state.bodies.y[grain] = 0.4 * r;  // overlaps the floor by 0.6 r
  // Its springs may belong to pairs that the move takes apart.
  std::erase_if(state.springs, [&](const TangentialSpring& t) { return t.first == grain || t.second == grain; });
  const Simulation sim = Simulation::restore(model, state, tracer, 2);
  const StateHealth h = sim.health(limit);
  EXPECT_TRUE(h.overlap_exceeded);
  EXPECT_EQ(h.overlap_body, grain);
  EXPECT_EQ(h.largest_overlap, r - state.bodies.y[grain]);  // the wall's overlap, as largest_overlap computes it
  expect_health_everywhere(model, state, tracer, limit, "a grain in the floor");
}

// Non-finite values: the lowest such id, wherever the shares cut; an overflowing sum of
// finite values counts as non-finite, as the plain scan counts it.
TEST(StateHealth, TheLowestNonFiniteBodyIsNamedForAnyShares) {
  Model model;
  bool tracer = false;
  const EngineState clean = stepped_state("periodic", model, tracer);
  const std::size_t n = clean.bodies.size();
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  for (const std::vector<std::size_t>& bodies : std::vector<std::vector<std::size_t>>{{n - 1}, {0}, {n / 2, n - 3}, {70, n / 3}}) {
    for (int kind = 0; kind < 3; ++kind) {
      EngineState state = clean;
      for (std::size_t i : bodies) {
        if (kind == 0) state.bodies.vx[i] = nan;
        if (kind == 1) state.bodies.omega[i] = -inf;
        if (kind == 2) { state.bodies.vx[i] = 1e308; state.bodies.vy[i] = 1e308; }  // the sum overflows
      }
      const Simulation one = Simulation::restore(model, state, tracer, 1);
      EXPECT_EQ(one.health(0.5).non_finite_body, bodies.front()) << "kind " << kind;
      expect_health_everywhere(model, state, tracer, 0.5, "kind " + std::to_string(kind) + " at " + std::to_string(bodies.front()));
    }
  }
}

// The fastest body: two bodies at the same largest speed in different shares, the lower wins.
TEST(StateHealth, TheFastestBodyIsTheLowestIdOnATie) {
  Model model;
  bool tracer = false;
  EngineState state = stepped_state("periodic", model, tracer);
  const std::size_t n = state.bodies.size(), low = n / 4, high = 3 * n / 4;
  for (std::size_t i : {high, low}) {
    state.bodies.vx[i] = 3.0;
    state.bodies.vy[i] = -4.0;
  }
  const Simulation one = Simulation::restore(model, state, tracer, 1);
  const StateHealth h = one.health(0.5);
  EXPECT_EQ(h.fastest_body, low);
  EXPECT_EQ(h.fastest_speed, 5.0);
  expect_health_everywhere(model, state, tracer, 0.5, "a tie for the fastest");
}

TEST(StateHealth, ALimitThatIsNotPositiveIsRefused) {
  Model model;
  bool tracer = false;
  const EngineState state = stepped_state("periodic", model, tracer);
  const Simulation sim = Simulation::restore(model, state, tracer, 1);
  EXPECT_THROW((void)sim.health(0.0), std::invalid_argument);
  EXPECT_THROW((void)sim.health(-1.0), std::invalid_argument);
  EXPECT_THROW((void)sim.health(std::numeric_limits<double>::quiet_NaN()), std::invalid_argument);
  // Velocities half a step behind are not read.
  Simulation pending = Simulation::restore(model, state, tracer, 1);
  pending.step(StepEnd::kick_pending);
  EXPECT_THROW((void)pending.health(0.5), std::logic_error);
  pending.complete_kick();
  EXPECT_NO_THROW((void)pending.health(0.5));
}
