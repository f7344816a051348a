// The step's arrays each start a page and fill whole pages (engine/page_array.hpp), so that
// a prefetcher running past one array's end cannot pull another thread's lines of the next
// array into its core. These tests pin that layout: a refactor back to std::vector's
// allocator would pass every other test and lose 2% of a team's step.
#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <new>
#include <utility>

#include "checkpoint/scenario.hpp"
#include "engine/page_array.hpp"
#include "engine/simulation.hpp"
#include "tests/ci_scene.hpp"
#include "tools/src/scene_setup.hpp"

namespace dragsim {
namespace {

constexpr std::uintptr_t kPage = 4096;

bool starts_a_page(const void* p) { return reinterpret_cast<std::uintptr_t>(p) % kPage == 0; }

TEST(PageArray, EveryAllocationStartsAPageAndIsWholePagesLong) {
  for (std::size_t n : {std::size_t{1}, std::size_t{511}, std::size_t{512}, std::size_t{513}, std::size_t{15107}}) {
    const PageArray<double> a(n, 1.0);
    EXPECT_TRUE(starts_a_page(a.data())) << n;
  }
  const PageArray<std::uint8_t> flags(3, 1);
  EXPECT_TRUE(starts_a_page(flags.data()));
  // Whole pages, so that nothing else malloc hands out lies on an array's last page.
  EXPECT_EQ(PageAligned<double>::bytes_for(1), 4096u);
  EXPECT_EQ(PageAligned<double>::bytes_for(512), 4096u);
  EXPECT_EQ(PageAligned<double>::bytes_for(513), 8192u);
  EXPECT_EQ(PageAligned<std::uint8_t>::bytes_for(4097), 8192u);
}

TEST(PageArray, AnImpossibleSizeThrowsInsteadOfWrapping) {
  PageAligned<double> allocator;
  EXPECT_THROW(allocator.allocate(std::numeric_limits<std::size_t>::max() / 4), std::bad_array_new_length);
  // n * 8 fits, but the round-up to a page would wrap.
  EXPECT_THROW(allocator.allocate(std::numeric_limits<std::size_t>::max() / 8), std::bad_array_new_length);
}

TEST(PageArray, TheEnginesStreamedArraysStartPages) {
  // The small CI scene (about 800 grains and a tracer), on a team of two.
  const Scenario s = dragsim_test::ci_scenario();
  const SceneSetup setup = build_scene(s, "");
  Simulation sim(s.model(), setup.bodies, setup.has_tracer, 2);
  sim.run(5);
  // The Simulation's own buffers (pair forces, wall springs) are private: the type of their
  // declarations says the same, and this checks what users and the step both reach.
  const Bodies& b = sim.bodies();
  const std::pair<const char*, const PageArray<double>*> doubles[] = {
      {"x", &b.x}, {"y", &b.y}, {"vx", &b.vx}, {"vy", &b.vy}, {"omega", &b.omega}, {"fx", &b.fx}, {"fy", &b.fy},
      {"torque", &b.torque}, {"radius", &b.radius}, {"mass", &b.mass}, {"inv_mass", &b.inv_mass},
      {"inertia", &b.inertia}, {"tangential_spring", &sim.contacts().tangential_spring}};
  for (const auto& [name, v] : doubles) {
    ASSERT_FALSE(v->empty()) << name;
    EXPECT_TRUE(starts_a_page(v->data())) << name;
  }
  const ContactList& c = sim.contacts();
  ASSERT_GT(c.size(), 0u);
  EXPECT_TRUE(starts_a_page(b.image_x.data()));
  EXPECT_TRUE(starts_a_page(b.image_y.data()));
  EXPECT_TRUE(starts_a_page(c.first.data()));
  EXPECT_TRUE(starts_a_page(c.second.data()));
  EXPECT_TRUE(starts_a_page(c.touching.data()));
  EXPECT_TRUE(starts_a_page(c.offsets.data()));
  EXPECT_TRUE(starts_a_page(c.incident.data()));
}

}  // namespace
}  // namespace dragsim
