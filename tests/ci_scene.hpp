// The small scene that CI can afford: a 40 x 30 box (about 800 grains) around a D = 6
// tracer, the other keys at their defaults. ci_scenario() for the tests that build an engine
// in process, ci_scene_sets() for those that run the binary.
#pragma once
#include <string>
#include <vector>

#include "checkpoint/scenario.hpp"

namespace dragsim_test {

// The keys that make the CI scene out of the defaults.
inline constexpr const char* kCiSceneOverrides[] = {"box.lx=40", "box.ly=30", "tracer.diameter=6"};

inline dragsim::Scenario ci_scenario(const std::vector<std::string>& overrides = {}) {
  dragsim::Scenario s;
  for (const char* o : kCiSceneOverrides) s.apply_override(o);
  for (const std::string& o : overrides) s.apply_override(o);
  return s;
}

// The same scene for the tests that run the dragsim binary: " --set KEY=VALUE" for each key.
inline std::string ci_scene_sets() {
  std::string sets;
  for (const char* o : kCiSceneOverrides) sets += std::string(" --set ") + o;
  return sets;
}

}  // namespace dragsim_test
