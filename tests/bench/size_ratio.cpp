// The cost per particle-step at a large N over the cost at a small N, measured so that the
// host's drift cancels: one process holds both engines and steps them in turn, in rounds
// of a block each (0.1 s and 1-1.5 s), one thread pinned to a core. bench.sh's runs of each size
// are minutes apart, and on this VM that alone moved the 971k / 15k ratio from 0.94 to 1.12
// on one morning (results/2026-12-22T0127Z.md and T0142Z.md).
// Each block is advances of 100 steps with samples every 10, as `dragsim run` steps
// between its stability checks (each advance starts with a pass over the bodies of its
// own, so both sizes must pay it as often); no output.
//   dragsim_size_ratio SCENARIO.toml SMALL.data BIG.data BIG_LX [rounds] [small steps] [big steps] [core]
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <vector>

#include "checkpoint/scenario.hpp"
#include "engine/simulation.hpp"
#include "tests/bench/quantile.hpp"
#include "tools/src/scene_setup.hpp"

using namespace dragsim;

namespace {

double seconds_for(Simulation& sim, long steps) {
  const auto t0 = std::chrono::steady_clock::now();
  for (long done = 0; done < steps; done += 100) sim.advance(std::min(100L, steps - done), StepEnd::complete, 10);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) try {
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s SCENARIO.toml SMALL.data BIG.data BIG_LX [rounds] [small steps] [big steps] [core]\n",
                 argv[0]);
    return 2;
  }
  const int rounds = argc > 5 ? std::atoi(argv[5]) : 20;
  const long small_steps = argc > 6 ? std::atol(argv[6]) : 300;
  const long big_steps = argc > 7 ? std::atol(argv[7]) : 100;
  const int core = argc > 8 ? std::atoi(argv[8]) : 0;
  if (rounds < 1 || small_steps < 1 || big_steps < 1) {
    std::fprintf(stderr, "rounds and steps must be at least 1\n");
    return 2;
  }
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(core, &set);
  if (pthread_setaffinity_np(pthread_self(), sizeof set, &set) != 0) {
    std::fprintf(stderr, "cannot pin to core %d\n", core);
    return 2;
  }
  const Scenario small_scene = Scenario::from_file(argv[1]);
  Scenario big_scene = small_scene;
  big_scene.apply_override(std::string("box.lx=") + argv[4]);
  SceneSetup small_setup = build_scene(small_scene, argv[2]);
  SceneSetup big_setup = build_scene(big_scene, argv[3]);
  Simulation small(small_scene.model(), std::move(small_setup.bodies), small_setup.has_tracer, 1);
  Simulation big(big_scene.model(), std::move(big_setup.bodies), big_setup.has_tracer, 1);
  const double n_small = static_cast<double>(small.bodies().size()), n_big = static_cast<double>(big.bodies().size());
  seconds_for(small, 100);  // first rebuilds, warm pages
  seconds_for(big, 100);

  std::vector<double> ratio, ns_small, ns_big;
  std::printf("round  %.0f ns  %.0f ns  ratio\n", n_small, n_big);
  for (int r = 0; r < rounds; ++r) {
    // In turn first and second: each size follows the other as often.
    double s = 0.0, b = 0.0;
    if (r % 2 == 0) {
      s = seconds_for(small, small_steps);
      b = seconds_for(big, big_steps);
    } else {
      b = seconds_for(big, big_steps);
      s = seconds_for(small, small_steps);
    }
    ns_small.push_back(1e9 * s / (n_small * static_cast<double>(small_steps)));
    ns_big.push_back(1e9 * b / (n_big * static_cast<double>(big_steps)));
    ratio.push_back(ns_big.back() / ns_small.back());
    std::printf("%5d  %8.2f  %8.2f  %.3f\n", r, ns_small.back(), ns_big.back(), ratio.back());
  }
  std::printf("%.0f over %.0f grains, per particle-step: median %.3f (quartiles %.3f-%.3f) of %d rounds on core %d; "
              "ns medians %.2f and %.2f\n",
              n_big, n_small, median(ratio), quantile(ratio, 0.25), quantile(ratio, 0.75), rounds, core,
              median(ns_small), median(ns_big));
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "dragsim_size_ratio: %s\n", e.what());
  return 1;
}
