// Work against precision: what each time step and run length buys. Not a test; run by
// tests/bench/work_precision.sh, which turns the CSV it prints into a table and plots.
//   1. binary collision: restitution and contact-duration error against dt;
//   2. elastic frictionless packing (eta = 0, zeta = 0): energy error over 100 tau;
//   3. steady tracer V (phi = 0.76, frictional, walls) against a small-dt reference;
//   4. the statistical error of V against run length and box size.
// Costs are wall seconds per tau of this process, and per tau of the 15k-body scene.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "engine/restitution.hpp"
#include "engine/simulation.hpp"
#include "checkpoint/scenario.hpp"
#include "tools/src/scene_setup.hpp"
#include "replay/statistics.hpp"

using namespace dragsim;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

void collision(double dt) {
  Model m;
  m.box_x = m.box_y = 40;
  m.y_boundary = YBoundary::periodic;
  m.grain_friction = m.wall_friction = m.rolling_resistance = 0.0;
  m.dt = dt;
  Bodies b;
  b.add(10, 20, 1, 1);
  b.add(11.05, 20, 1, 1);
  b.vx[0] = 0.05;
  b.vx[1] = -0.05;
  Simulation sim(m, b, false);
  long first = -1, last = -1;
  for (long s = 0; s < static_cast<long>(400.0 / dt); ++s) {
    sim.step();
    const double overlap = 1.0 - (sim.bodies().x[1] - sim.bodies().x[0]);
    if (overlap > 0 && first < 0) first = sim.step_count();
    if (overlap > 0) last = sim.step_count();
    if (first >= 0 && overlap < -0.01) break;
    if (!std::isfinite(overlap)) break;
  }
  const double e = (sim.bodies().vx[1] - sim.bodies().vx[0]) / 0.1;
  const double exact_e = restitution_coefficient(1.0, 0.75, 0.5);
  const double duration = (last - first + 1) * dt, exact_t = contact_duration(1.0, 0.75, 0.5);
  std::printf("collision,%g,%.6e,%.6e\n", dt, std::fabs(e - exact_e) / exact_e, std::fabs(duration - exact_t) / exact_t);
}

void elastic_energy(double dt) {
  Scenario s;
  for (const char* o : {"box.lx=40", "box.ly=40", "box.y_boundary=periodic", "tracer.diameter=0", "grains.phi=0.80",
                        "grains.mu_s=0", "contact.eta_n=0", "contact.rolling_resistance=0"})
    s.apply_override(o);
  s.set("run.dt", dt);
  SceneSetup setup = build_scene(s, "");
  // Give every grain a velocity (a granular temperature of about 1e-4), deterministically.
  std::uint64_t state = 7;
  for (std::size_t i = 0; i < setup.bodies.size(); ++i) {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    setup.bodies.vx[i] = 0.02 * (static_cast<double>(state >> 11) * 0x1.0p-53 - 0.5);
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    setup.bodies.vy[i] = 0.02 * (static_cast<double>(state >> 11) * 0x1.0p-53 - 0.5);
  }
  Simulation sim(s.model(), setup.bodies, false);
  const double e0 = sim.kinetic_energy() + sim.elastic_energy();
  double worst = 0.0;
  const long steps = std::lround(100.0 / dt);
  const auto t0 = Clock::now();
  for (long k = 0; k < steps; ++k) {
    sim.step();
    if (k % 10 == 0) worst = std::max(worst, std::fabs(sim.kinetic_energy() + sim.elastic_energy() - e0) / e0);
    if (!std::isfinite(worst) || worst > 1.0) break;
  }
  std::printf("energy,%g,%.6e,%.4f,%zu\n", dt, worst, seconds_since(t0) / 100.0, sim.bodies().size());
}

// Mean tracer speed and its block error over the second half of a run of `tau` tau.
void steady_speed(const char* tag, double dt, double tau, double lx, double ly) {
  Scenario s;
  for (const char* o : {"grains.phi=0.76", "tracer.force=0.5"}) s.apply_override(o);
  s.set("box.lx", lx);
  s.set("box.ly", ly);
  s.set("run.dt", dt);
  SceneSetup setup = build_scene(s, "");
  Simulation sim(s.model(), setup.bodies, true);
  const long steps = std::lround(tau / dt), every = std::max(1L, std::lround(0.1 / dt));
  std::vector<double> v;
  const auto t0 = Clock::now();
  for (long k = 1; k <= steps; ++k) {
    sim.step();
    if (k % every == 0) v.push_back(-sim.bodies().vx[0]);
  }
  const double cost = seconds_since(t0) / tau;
  const BlockMean late = block_average(v, v.size() / 2, v.size());
  std::printf("%s,%g,%g,%g,%zu,%.6f,%.6f,%.4f\n", tag, dt, lx, ly, sim.bodies().size(), late.mean, late.stderr_, cost);
  if (std::string(tag) == "length") {
    // Statistical error against window length, from the same series (sample spacing 0.1 tau).
    for (double window : {25.0, 50.0, 100.0, 200.0, 400.0}) {
      const std::size_t n = static_cast<std::size_t>(window / 0.1);
      if (n > v.size() / 2) break;
      const BlockMean w = block_average(v, v.size() - n, v.size());
      std::printf("window,%g,%g,%.6f,%.6f\n", dt, window, w.mean, w.stderr_);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  const std::string part = argc > 1 ? argv[1] : "all";
  if (part == "all" || part == "collision")
    for (double dt : {0.0005, 0.001, 0.002, 0.004, 0.008, 0.016, 0.032, 0.064, 0.128, 0.256, 0.512}) collision(dt);
  if (part == "all" || part == "energy")
    for (double dt : {0.0005, 0.001, 0.002, 0.004, 0.008, 0.016, 0.032, 0.064, 0.128, 0.256, 0.512, 1.024}) elastic_energy(dt);
  if (part == "all" || part == "steady")
    for (double dt : {0.0005, 0.001, 0.002, 0.004, 0.008, 0.016, 0.032}) steady_speed("steady", dt, 300.0, 60.0, 40.0);
  if (part == "all" || part == "length") {
    steady_speed("length", 0.002, 1000.0, 60.0, 40.0);
    steady_speed("box", 0.002, 300.0, 105.0, 52.5);
    steady_speed("box", 0.002, 300.0, 210.0, 105.0);
  }
  return 0;
}
