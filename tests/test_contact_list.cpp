// The list rebuild with a body that blew up. A NaN or huge position reaches a rebuild before
// the next stability check (every 100 steps) sees it. Its cell comes from a clamp done in
// double (engine/cell_index.hpp): converting NaN or 1e300 to int is undefined behaviour,
// which on x86 happens to give INT_MIN, so only the helpers' own tests below (and UBSan)
// would see the old code fail. The other bodies' pairs must be the ones they have without
// the broken body, so the check that follows still names the right body.
#include <gtest/gtest.h>

#include <climits>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "checkpoint/scenario.hpp"
#include "engine/cell_index.hpp"
#include "engine/contact_list.hpp"
#include "tests/ci_scene.hpp"
#include "tools/src/scene_setup.hpp"

using namespace dragsim;

namespace {

struct Scene {
  Model model;
  Bodies bodies;
  bool has_tracer = false;
};

// The small CI scene (about 800 grains, a D = 6 tracer), with walls or periodic in y.
Scene small_scene(const std::string& y_boundary) {
  const Scenario s = dragsim_test::ci_scenario({"box.y_boundary=" + y_boundary});
  const SceneSetup setup = build_scene(s, "");
  return {s.model(), setup.bodies, setup.has_tracer};
}

// The list's pairs that do not involve `body`.
std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs_without(const ContactList& c, std::uint32_t body) {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> out;
  for (std::size_t k = 0; k < c.size(); ++k)
    if (c.first[k] != body && c.second[k] != body) out.emplace_back(c.first[k], c.second[k]);
  return out;
}

void expect_rebuild_survives(const std::string& y_boundary, std::uint32_t body, double bad_x, double bad_y) {
  const Scene scene = small_scene(y_boundary);
  ContactList healthy;
  healthy.rebuild(scene.bodies, scene.model, scene.has_tracer, 0.2);
  Bodies broken = scene.bodies;
  broken.x[body] = bad_x;
  broken.y[body] = bad_y;
  ContactList list;
  ASSERT_NO_THROW(list.rebuild(broken, scene.model, scene.has_tracer, 0.2));
  EXPECT_EQ(pairs_without(list, body), pairs_without(healthy, body));
  // A body at NaN or far outside the box touches nothing.
  EXPECT_EQ(list.size(), pairs_without(list, body).size()) << "body " << body << " is in a pair";
}

// What the rebuild computed before: the conversion first, then the clamp (defined only
// where the value fits in int).
int old_clamped_cell(double v, int n) { return std::clamp(static_cast<int>(v), 0, n - 1); }

TEST(CellIndex, TheSameCellsAsTheConversionWhereverItWasDefined) {
  const int n = 131;
  std::vector<double> values = {0.0, -0.0, -0.5, -0.999999, -1.0, -7.5, 0.5, 1.0, 129.999, 130.0,
                                std::nextafter(130.0, 0.0), std::nextafter(131.0, 0.0), 131.0, 1e6,
                                static_cast<double>(INT_MAX), static_cast<double>(INT_MIN) + 1.0};
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-200.0, 400.0);
  for (int i = 0; i < 100000; ++i) values.push_back(u(rng));
  for (const double v : values) {
    EXPECT_EQ(clamped_cell(v, n), old_clamped_cell(v, n)) << v;
    // And the floor's cell, as the packing's binning takes it.
    EXPECT_EQ(clamped_cell(v, n), std::clamp(static_cast<int>(std::floor(v)), 0, n - 1)) << v;
    if (std::fabs(v) <= 2.0 * kMaxCellsPerAxis) {
      EXPECT_EQ(floor_cell(v), static_cast<int>(std::floor(v))) << v;
    }
  }
}

TEST(CellIndex, NaNAndValuesPastIntsRangeGiveACellAtAnEnd) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(clamped_cell(nan, 50), 0);
  EXPECT_EQ(clamped_cell(inf, 50), 49);
  EXPECT_EQ(clamped_cell(-inf, 50), 0);
  EXPECT_EQ(clamped_cell(1e300, 50), 49);
  EXPECT_EQ(clamped_cell(-1e300, 50), 0);
  EXPECT_EQ(floor_cell(nan), -2 * kMaxCellsPerAxis);
  EXPECT_EQ(floor_cell(-inf), -2 * kMaxCellsPerAxis);
  EXPECT_EQ(floor_cell(inf), 2 * kMaxCellsPerAxis);
  EXPECT_EQ(floor_cell(1e300), 2 * kMaxCellsPerAxis);
  EXPECT_EQ(floor_cell(-1e300), -2 * kMaxCellsPerAxis);
  // A span between the two ends, as visit_cells forms it, stays inside int.
  EXPECT_GT(static_cast<long>(floor_cell(inf)) - floor_cell(-inf) + 1, 0);
  EXPECT_LT(static_cast<long>(floor_cell(inf)) - floor_cell(-inf) + 1, static_cast<long>(INT_MAX));
}

TEST(ContactList, ABoxOfMoreCellsThanTheGridTakesIsRefusedByName) {
  Scene scene = small_scene("walls");
  scene.model.box_x = 4.0e6;  // 2.5 million cells of 1.6 d along x: past 2^20
  ContactList list;
  try {
    list.rebuild(scene.bodies, scene.model, scene.has_tracer, 0.2);
    FAIL() << "a box of 2.5 million cells per axis was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("box too large for the neighbour cells"), std::string::npos) << e.what();
  }
}

TEST(ContactList, AGrainAtNaNOrFarOutsideTheBoxLeavesTheOtherPairsAsTheyWere) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const std::string& y : {std::string("walls"), std::string("periodic")}) {
    SCOPED_TRACE(y);
    expect_rebuild_survives(y, 100, nan, 10.0);
    expect_rebuild_survives(y, 100, 10.0, nan);
    expect_rebuild_survives(y, 100, 1e300, -1e300);
    expect_rebuild_survives(y, 100, -std::numeric_limits<double>::infinity(), 5.0);
  }
}

TEST(ContactList, ATracerAtNaNOrFarOutsideTheBoxLeavesTheGrainsPairsAsTheyWere) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const std::string& y : {std::string("walls"), std::string("periodic")}) {
    SCOPED_TRACE(y);
    expect_rebuild_survives(y, 0, nan, nan);
    expect_rebuild_survives(y, 0, 1e300, 1e300);
    expect_rebuild_survives(y, 0, -1e300, std::numeric_limits<double>::infinity());
  }
}

}  // namespace
