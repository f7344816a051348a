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
Scene small_scene(const std::string& y_boundary, const std::vector<std::string>& more = {}) {
  std::vector<std::string> sets = {"box.y_boundary=" + y_boundary};
  sets.insert(sets.end(), more.begin(), more.end());
  const Scenario s = dragsim_test::ci_scenario(sets);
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

// Every pair that the rebuild's test keeps, found by testing all pairs: the tracer's reach
// with its own skin, the grains' with the list's, the same arithmetic as the rebuild's.
std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs_by_all_pairs(const Scene& scene, double skin) {
  const Bodies& b = scene.bodies;
  const Model& m = scene.model;
  const bool periodic_y = m.y_boundary == YBoundary::periodic;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> out;
  const auto n = static_cast<std::uint32_t>(b.size());
  for (std::uint32_t i = 0; i < n; ++i) {
    for (std::uint32_t j = i + 1; j < n; ++j) {
      const double dx = minimum_image(b.x[i] - b.x[j], m.box_x);
      const double dy = periodic_y ? minimum_image(b.y[i] - b.y[j], m.box_y) : b.y[i] - b.y[j];
      const double own_skin = scene.has_tracer && i == 0 ? ContactList::tracer_skin(skin) : skin;
      const double reach = b.radius[i] + b.radius[j] + own_skin;
      if (dx * dx + dy * dy < reach * reach) out.emplace_back(i, j);
    }
  }
  return out;
}

// The cell search finds each pair in reach once, in canonical order, whatever the cells:
// many (skin 0.2), three along a periodic axis (each neighbour line wraps), and one or two
// rows between walls; numbered along x (40 x 30 between walls, 40 x 50 periodic) or along
// y (40 x 30 periodic, 100 x 30 between walls: the ids' axis, packing.hpp); with the bodies
// moved along x and y so that they sit on the seams.
TEST(ContactList, ItsPairsAreThoseThatATestOfAllPairsKeeps) {
  for (const std::string& y :
       {std::string("walls"), std::string("periodic"), std::string("walls, long"), std::string("periodic, tall")}) {
    for (const double skin : {0.2, 0.9, 8.0, 11.0}) {
      for (const double shift : {0.0, 0.37, 19.5}) {
        SCOPED_TRACE(y + " skin " + std::to_string(skin) + " shift " + std::to_string(shift));
        Scene scene = y == "walls, long"      ? small_scene("walls", {"box.lx=100"})
                      : y == "periodic, tall" ? small_scene("periodic", {"box.ly=50"})
                                              : small_scene(y);
        for (std::size_t i = 0; i < scene.bodies.size(); ++i) {
          scene.bodies.x[i] = std::fmod(scene.bodies.x[i] + shift, scene.model.box_x);
          if (y.starts_with("periodic")) scene.bodies.y[i] = std::fmod(scene.bodies.y[i] + 0.5 * shift, scene.model.box_y);
        }
        ContactList list;
        try {
          list.rebuild(scene.bodies, scene.model, scene.has_tracer, skin);
        } catch (const std::invalid_argument& e) {  // fewer than 3 cells along a periodic axis
          EXPECT_GE(skin, 8.0) << e.what();
          continue;
        }
        std::vector<std::pair<std::uint32_t, std::uint32_t>> listed;
        for (std::size_t k = 0; k < list.size(); ++k) listed.emplace_back(list.first[k], list.second[k]);
        const auto expected = pairs_by_all_pairs(scene, skin);
        EXPECT_EQ(listed, expected);
        EXPECT_GT(expected.size(), scene.bodies.size());
        // Each body's incident pairs, by ascending partner id.
        for (std::uint32_t body = 0; body + 1 < list.offsets.size(); ++body) {
          long last_partner = -1;
          for (std::uint32_t e = list.offsets[body]; e < list.offsets[body + 1]; ++e) {
            const std::uint32_t k = list.incident[e] >> 1;
            const bool is_second = list.incident[e] & 1u;
            ASSERT_EQ(is_second ? list.second[k] : list.first[k], body);
            const long partner = is_second ? list.first[k] : list.second[k];
            ASSERT_GT(partner, last_partner) << "body " << body;
            last_partner = partner;
          }
        }
      }
    }
  }
}

// A team's rebuild: the search split into parts by ranges of first bodies, some empty, the
// tracer alone or with grains, joined in order, gives one thread's list, springs and flags
// carried over included (the springs set by hand, then the bodies moved a little).
TEST(ContactList, ASearchSplitIntoPartsGivesTheSameListAsOneThreads) {
  for (const std::string& y : {std::string("walls"), std::string("periodic")}) {
    SCOPED_TRACE(y);
    Scene scene = small_scene(y);
    const auto n = static_cast<std::uint32_t>(scene.bodies.size());
    const std::vector<std::vector<std::uint32_t>> splits = {
        {0, n}, {0, 1, n}, {0, 0, 37, 37, n / 3, n}, {0, n / 2, n / 2 + 1, n, n}};
    for (const auto& cuts : splits) {
      SCOPED_TRACE("cuts of " + std::to_string(cuts.size() - 1) + " parts");
      ContactList whole, split;
      std::vector<ContactList::SearchPart> parts(cuts.size() - 1);
      std::vector<ContactList::SearchPart*> part_list;
      for (auto& part : parts) part_list.push_back(&part);
      auto rebuild_split = [&](const Bodies& bodies) {
        split.begin_rebuild(bodies, scene.model, scene.has_tracer, 0.3);
        // In reverse, as threads may finish in any order.
        for (std::size_t k = parts.size(); k-- > 0;) split.search(bodies, scene.model, cuts[k], cuts[k + 1], parts[k]);
        split.end_rebuild(bodies, part_list);
      };
      Bodies bodies = scene.bodies;
      for (int round = 0; round < 2; ++round) {
        whole.rebuild(bodies, scene.model, scene.has_tracer, 0.3);
        rebuild_split(bodies);
        ASSERT_EQ(std::vector<std::uint32_t>(split.first.begin(), split.first.end()),
                  std::vector<std::uint32_t>(whole.first.begin(), whole.first.end()));
        ASSERT_EQ(std::vector<std::uint32_t>(split.second.begin(), split.second.end()),
                  std::vector<std::uint32_t>(whole.second.begin(), whole.second.end()));
        EXPECT_EQ(std::vector<std::uint32_t>(split.offsets.begin(), split.offsets.end()),
                  std::vector<std::uint32_t>(whole.offsets.begin(), whole.offsets.end()));
        EXPECT_EQ(std::vector<std::uint32_t>(split.incident.begin(), split.incident.end()),
                  std::vector<std::uint32_t>(whole.incident.begin(), whole.incident.end()));
        EXPECT_EQ(std::vector<double>(split.tangential_spring.begin(), split.tangential_spring.end()),
                  std::vector<double>(whole.tangential_spring.begin(), whole.tangential_spring.end()));
        EXPECT_EQ(std::vector<std::uint8_t>(split.touching.begin(), split.touching.end()),
                  std::vector<std::uint8_t>(whole.touching.begin(), whole.touching.end()));
        for (const auto& part : parts) EXPECT_EQ(part.first.capacity(), 0u) << "a part kept its room";
        if (round == 1) {
          long carried = 0;
          for (double xi : whole.tangential_spring) carried += xi != 0.0;
          EXPECT_GT(carried, 100) << "few springs were carried over";
        }
        // Springs and flags on every pair, then a small move: the next rebuild carries them.
        for (std::size_t k = 0; k < whole.size(); ++k) {
          whole.tangential_spring[k] = split.tangential_spring[k] = 1e-3 * static_cast<double>(k + 1);
          whole.touching[k] = split.touching[k] = static_cast<std::uint8_t>(k % 3);
        }
        for (std::size_t i = 0; i < bodies.size(); ++i) {
          bodies.x[i] = std::fmod(bodies.x[i] + 0.05 * std::sin(static_cast<double>(i)) + scene.model.box_x, scene.model.box_x);
          bodies.y[i] += 0.05 * std::cos(static_cast<double>(i));
        }
      }
    }
  }
}

}  // namespace
