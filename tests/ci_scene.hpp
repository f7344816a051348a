// The small scene that CI can afford, for the tests that build an engine in process: a
// 40 x 30 box (about 800 grains) around a D = 6 tracer, the other keys at their defaults.
#pragma once
#include <string>
#include <vector>

#include "checkpoint/scenario.hpp"

namespace dragsim_test {

inline dragsim::Scenario ci_scenario(const std::vector<std::string>& overrides = {}) {
  dragsim::Scenario s;
  for (const char* o : {"box.lx=40", "box.ly=30", "tracer.diameter=6"}) s.apply_override(o);
  for (const std::string& o : overrides) s.apply_override(o);
  return s;
}

}  // namespace dragsim_test
