#include "tools/src/scene_setup.hpp"

#include <omp.h>

#include <chrono>
#include <cmath>

#include "checkpoint/errors.hpp"
#include "engine/packing.hpp"
#include "tools/src/initial_state.hpp"

namespace dragsim {

SceneSetup build_scene(const Scenario& scenario, const std::string& initial_file) {
  SceneSetup s;
  const Model model = scenario.model();
  const double tracer_d = scenario.real("tracer.diameter");
  s.has_tracer = tracer_d > 0.0;
  const double cx = 0.5 * model.box_x, cy = 0.5 * model.box_y;
  if (s.has_tracer) {
    double mass = scenario.real("tracer.mass");
    if (mass == 0.0) mass = tracer_d * tracer_d;  // same areal density: M = (D/d)^2 m
    s.bodies.add(cx, cy, tracer_d, mass);
  }
  GrainSet grains;
  const auto start = std::chrono::steady_clock::now();
  if (initial_file.empty()) {
    const PackingRequest request = scenario.packing_request();
    // The packing uses the run's thread count (its result never depends on it), so a
    // sweep of one-thread runs does not oversubscribe the machine.
    omp_set_num_threads(static_cast<int>(scenario.integer("run.threads")));
    Packing p = make_packing(request);
    grains.x = std::move(p.x);
    grains.y = std::move(p.y);
    grains.diameter = std::move(p.diameter);
    s.packing_iterations = p.iterations;
    s.source = "FIRE packing, seed " + std::to_string(request.seed);
  } else {
    grains = read_initial_state(initial_file);
    if (grains.has_box && (std::fabs(grains.box_x - model.box_x) > 1e-9 || std::fabs(grains.box_y - model.box_y) > 1e-9))
      throw InputError(initial_file + ": its box is " + std::to_string(grains.box_x) + " x " +
                       std::to_string(grains.box_y) + " but the scenario's is " + std::to_string(model.box_x) +
                       " x " + std::to_string(model.box_y) + "; set box.lx and box.ly to match");
    for (std::size_t i = 0; i < grains.x.size(); ++i) {
      grains.x[i] -= model.box_x * std::floor(grains.x[i] / model.box_x);
      if (model.has_walls() && (grains.y[i] < 0.0 || grains.y[i] > model.box_y))
        throw InputError(initial_file + ": grain " + std::to_string(i + 1) + " at y = " + std::to_string(grains.y[i]) +
                         " is outside the walls (0, " + std::to_string(model.box_y) + ")");
      if (!model.has_walls()) grains.y[i] -= model.box_y * std::floor(grains.y[i] / model.box_y);
    }
    if (s.has_tracer)
      s.removed_by_tracer = remove_overlapping(grains, cx, cy, tracer_d, model.box_x, model.box_y, !model.has_walls());
    // Files come in any order (LAMMPS's is random); ids follow space, for the caches.
    const std::vector<int> order = memory_order(grains.x, grains.y, model.box_x, model.box_y, !model.has_walls());
    GrainSet sorted = grains;
    for (std::size_t k = 0; k < order.size(); ++k) {
      sorted.x[k] = grains.x[order[k]];
      sorted.y[k] = grains.y[order[k]];
      sorted.diameter[k] = grains.diameter[order[k]];
    }
    grains = std::move(sorted);
    s.source = initial_file;
  }
  s.packing_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (std::size_t i = 0; i < grains.x.size(); ++i) {
    const double d = grains.diameter[i];
    s.bodies.add(grains.x[i], grains.y[i], d, d * d);  // areal density: m = (d_i / d)^2 m
  }
  s.grains = static_cast<int>(grains.x.size());
  if (s.grains == 0) throw InputError("the scene has no grains");
  PackingRequest geometry = scenario.packing_request();
  geometry.tracer_diameter = s.has_tracer ? tracer_d : 0.0;
  s.packing_overlap = largest_overlap(geometry, grains.x, grains.y, grains.diameter);
  const double small = scenario.real("grains.small_diameter");
  if (!initial_file.empty() && s.packing_overlap > 0.5 * small)
    throw InputError(initial_file + ": grains overlap by up to " + std::to_string(s.packing_overlap) +
                     " d, over half a small grain, where the linear contact law means nothing; relax the "
                     "configuration first (or start from a packing)");
  return s;
}

AreaFraction area_fraction(const Bodies& bodies, bool has_tracer, double box_x, double box_y) {
  double area = 0.0;
  for (std::size_t i = has_tracer ? 1 : 0; i < bodies.size(); ++i) area += M_PI * bodies.radius[i] * bodies.radius[i];
  const double box = box_x * box_y;
  const double tracer = has_tracer ? M_PI * bodies.radius[0] * bodies.radius[0] : 0.0;
  return {area / box, area / (box - tracer)};
}

}  // namespace dragsim
