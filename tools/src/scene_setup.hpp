// Builds the bodies of a scene from a scenario: the tracer (body 0) at the box centre,
// then the grains, from a fresh packing or from an --initial file.
#pragma once
#include <string>

#include "engine/bodies.hpp"
#include "checkpoint/scenario.hpp"

namespace dragsim {

struct SceneSetup {
  Bodies bodies;
  bool has_tracer = false;
  int grains = 0;
  long packing_iterations = 0;     // 0 when read from a file
  double packing_overlap = 0.0;    // largest overlap of the start state
  double packing_seconds = 0.0;
  int removed_by_tracer = 0;       // --initial: grains that overlapped the tracer's disk
  std::string source;              // "packing seed N" or the file name
};

// Throws ScenarioError / InputError (bad input) or PackingError (unreachable phi).
SceneSetup build_scene(const Scenario& scenario, const std::string& initial_file);

// Area fraction in MODEL.md's two conventions: over lx ly, and over the free area
// lx ly - pi D^2 / 4 (the tracer removed).
struct AreaFraction { double nominal, free_area; };
AreaFraction area_fraction(const Bodies& bodies, bool has_tracer, double box_x, double box_y);

}  // namespace dragsim
