// The step's arrays each start a page and fill whole pages (engine/page_array.hpp), so that
// a prefetcher running past one array's end cannot pull another thread's lines of the next
// array into its core. These tests pin that layout: a refactor back to std::vector's
// allocator would pass every other test and lose 2% of a team's step.
#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <new>

#include "checkpoint/scenario.hpp"
#include "engine/page_array.hpp"
#include "engine/simulation.hpp"
#include "tools/src/scene_setup.hpp"

namespace dragsim {
namespace {

constexpr std::uintptr_t kPage = 4096;

bool starts_a_page(const void* p) { return reinterpret_cast<std::uintptr_t>(p) % kPage == 0; }

TEST(PageArray, EveryAllocationStartsAPageAndHoldsWholePages) {
  for (std::size_t n : {std::size_t{1}, std::size_t{511}, std::size_t{512}, std::size_t{513}, std::size_t{15107}}) {
    PageArray<double> a(n, 1.0), b(n, 2.0);
    EXPECT_TRUE(starts_a_page(a.data())) << n;
    EXPECT_TRUE(starts_a_page(b.data())) << n;
    // Whole pages each: the two never share one.
    const auto a0 = reinterpret_cast<std::uintptr_t>(a.data()), b0 = reinterpret_cast<std::uintptr_t>(b.data());
    const std::uintptr_t pages = (n * sizeof(double) + kPage - 1) / kPage * kPage;
    EXPECT_TRUE(a0 + pages <= b0 || b0 + pages <= a0) << n;
  }
  PageArray<std::uint8_t> flags(3, 1);
  EXPECT_TRUE(starts_a_page(flags.data()));
}

TEST(PageArray, AnImpossibleSizeThrowsInsteadOfWrapping) {
  PageAligned<double> allocator;
  EXPECT_THROW(allocator.allocate(std::numeric_limits<std::size_t>::max() / 4), std::bad_array_new_length);
}

TEST(PageArray, TheEnginesStreamedArraysStartPages) {
  // The small CI scene (about 800 grains and a tracer), on a team of two.
  Scenario s;
  for (const char* o : {"box.lx=40", "box.ly=30", "tracer.diameter=6"}) s.apply_override(o);
  const SceneSetup setup = build_scene(s, "");
  Simulation sim(s.model(), setup.bodies, setup.has_tracer, 2);
  sim.run(5);
  const Bodies& b = sim.bodies();
  for (const PageArray<double>* v : {&b.x, &b.y, &b.vx, &b.vy, &b.omega, &b.fx, &b.fy, &b.torque, &b.radius})
    EXPECT_TRUE(starts_a_page(v->data()));
  EXPECT_TRUE(starts_a_page(b.image_x.data()));
  EXPECT_TRUE(starts_a_page(b.image_y.data()));
  const ContactList& c = sim.contacts();
  EXPECT_TRUE(starts_a_page(c.first.data()));
  EXPECT_TRUE(starts_a_page(c.second.data()));
  EXPECT_TRUE(starts_a_page(c.tangential_spring.data()));
  EXPECT_TRUE(starts_a_page(c.touching.data()));
  EXPECT_TRUE(starts_a_page(c.offsets.data()));
  EXPECT_TRUE(starts_a_page(c.incident.data()));
}

}  // namespace
}  // namespace dragsim
