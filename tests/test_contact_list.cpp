// The list rebuild with a body that blew up. A NaN or huge position reaches a rebuild before
// the next stability check (every 100 steps) sees it. Its cell must then come out of a clamp
// done in double: converting NaN or 1e300 to int is undefined behaviour. The other bodies'
// pairs must be the ones they have without it, so the check that follows still names the
// right body.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "checkpoint/scenario.hpp"
#include "engine/contact_list.hpp"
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
  Scenario s;
  for (const char* o : {"box.lx=40", "box.ly=30", "tracer.diameter=6"}) s.apply_override(o);
  s.apply_override("box.y_boundary=" + y_boundary);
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
  for (std::size_t k = 0; k < list.size(); ++k) EXPECT_TRUE(list.first[k] != body && list.second[k] != body);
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
