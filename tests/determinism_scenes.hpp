// The CI scenes of the determinism tests (tests/test_determinism.cpp and
// tests/test_vector_kernels.cpp): each with its pinned golden digest, the tracer pulled with
// 0.5, and a comparison of two engines' contact changes. A deliberate physics change must
// update the golden values here, visibly, in review.
#pragma once
#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <vector>

#include "checkpoint/scenario.hpp"
#include "engine/simulation.hpp"
#include "tests/ci_scene.hpp"

namespace {

using dragsim::ContactChange;
using dragsim::Scenario;

struct CiScene {
  const char* name;
  std::vector<std::string> overrides;
  std::uint64_t golden;
};

// The small CI scene (tests/ci_scene.hpp: ~800 grains, a D = 6 tracer; runs of 3000 steps
// here), its tracer pulled with 0.5, these settings on top.
Scenario ci_scenario(std::vector<std::string> overrides = {}) {
  overrides.insert(overrides.begin(), "tracer.force=0.5");
  return dragsim_test::ci_scenario(overrides);
}

// Two engines' contact changes of one step, record by record.
::testing::AssertionResult same_changes(const std::vector<ContactChange>& a, const std::vector<ContactChange>& b) {
  if (a.size() != b.size())
    return ::testing::AssertionFailure() << a.size() << " against " << b.size() << " contact changes";
  for (std::size_t e = 0; e < a.size(); ++e)
    if (a[e].first != b[e].first || a[e].second != b[e].second || a[e].begin != b[e].begin)
      return ::testing::AssertionFailure() << "contact change " << e << " differs: (" << a[e].first << ", " << a[e].second
                                           << ", " << a[e].begin << ") against (" << b[e].first << ", " << b[e].second
                                           << ", " << b[e].begin << ")";
  return ::testing::AssertionSuccess();
}

// Re-pinned on purpose: 2026-12-12, the periodic scene's grains got their ids in columns
// (engine/packing.hpp memory_order): the same positions, other ids, so other sums.
// Re-pinned on purpose: 2026-12-15, the digest became XXH64 (seed 0, libxxhash) over the byte
// layout of README.md's "Checking a digest by hand", replacing the hand-made mixer; the
// trajectories did not change (every checkpoint array is bitwise the same). Before:
// 3784c2b2c1485954, a5fb45ce934e74df, 84a6f6448501c934, c3a9541788606e09.
const std::vector<CiScene>& ci_scenes() {
  static const std::vector<CiScene> scenes = {
      {"frictional walls", {}, 0x85f1cbfeef3858caULL},
      {"frictionless walls", {"grains.mu_s=0"}, 0x9017627c6299da79ULL},
      {"plate friction 1e-3", {"grains.mu_s=0", "plate.mu=1e-3"}, 0xad9a9179f6ea207eULL},
      {"periodic y no rolling resistance", {"box.y_boundary=periodic", "contact.rolling_resistance=0"}, 0xa1fec56c93ff2759ULL},
  };
  return scenes;
}

// The CI scene with a thin skin and a strong pull: list rebuilds every few dozen steps.
Scenario rebuilding_scenario(const CiScene& scene) {
  std::vector<std::string> overrides = scene.overrides;
  overrides.push_back("run.skin=0.05");
  overrides.push_back("tracer.force=20");
  return ci_scenario(overrides);
}

}  // namespace
