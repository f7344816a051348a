// Step-loop profile of one scene: timing of the bare engine step (no output), the contact
// list's shape (candidate pairs and touching pairs per body, rebuilds), and the digest, so
// that a kernel change can be timed and checked for identical bits in one run.
// DRAGSIM_BALANCE=0 keeps the threads' shares equal (no load balancing); DRAGSIM_PASS_CHUNK
// sets the force pass's chunk in blocks of 64 bodies (Simulation::set_pass_chunk);
// DRAGSIM_PREFETCH_FROM=bodies moves the pair loop's prefetch threshold (kPrefetchPairsFrom),
// DRAGSIM_RING_FROM=bodies the pair ring's (kPairRingFrom).
//   [DRAGSIM_PAIR_KERNEL=scalar|avx2|avx512] [DRAGSIM_BALANCE=0] [DRAGSIM_PASS_CHUNK=blocks] [DRAGSIM_PREFETCH_FROM=bodies] [DRAGSIM_RING_FROM=bodies] dragsim_step_profile SCENARIO.toml [INITIAL|-] [steps] [threads]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <algorithm>
#include <vector>

#include "engine/simulation.hpp"
#include "checkpoint/scenario.hpp"
#include "tools/src/scene_setup.hpp"

using namespace dragsim;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s SCENARIO.toml [INITIAL|-] [steps] [threads]\n", argv[0]);
    return 2;
  }
  const Scenario scenario = Scenario::from_file(argv[1]);
  const std::string initial = argc > 2 && std::string(argv[2]) != "-" ? argv[2] : "";
  const long steps = argc > 3 ? std::atol(argv[3]) : 3000;
  const int threads = argc > 4 ? std::atoi(argv[4]) : 1;
  SceneSetup setup = build_scene(scenario, initial);
  Simulation sim(scenario.model(), std::move(setup.bodies), setup.has_tracer, threads);
  const char* kernel = std::getenv("DRAGSIM_PAIR_KERNEL");  // scalar | avx2 | avx512 (default: automatic)
  if (kernel) sim.set_pair_kernel(parse_pair_kernel(kernel));
  const char* balance = std::getenv("DRAGSIM_BALANCE");
  if (balance && std::string(balance) == "0") sim.set_load_balancing(false);
  if (const char* chunk = std::getenv("DRAGSIM_PASS_CHUNK")) sim.set_pass_chunk(std::atol(chunk));
  if (const char* from = std::getenv("DRAGSIM_PREFETCH_FROM")) sim.set_pair_prefetch_from(std::atol(from));
  if (const char* from = std::getenv("DRAGSIM_RING_FROM")) sim.set_pair_ring_from(std::atol(from));
  sim.run(100);  // warm caches and the first rebuilds
  const long rebuilds0 = sim.contacts().rebuild_count();
  const auto t0 = std::chrono::steady_clock::now();
  sim.run(steps);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double n = static_cast<double>(sim.bodies().size());
  std::printf("kernel %s  bodies %.0f  ns/particle-step %.2f  pairs/body %.2f  touching/body %.2f  rebuilds %ld  digest %016llx\n",
              pair_kernel_name(sim.pair_kernel()), n, 1e9 * s / (steps * n), sim.contacts().size() / n, sim.touching_pairs() / n,
              sim.contacts().rebuild_count() - rebuilds0, static_cast<unsigned long long>(sim.state_digest()));
  std::printf("thread shares (blocks of %ld bodies):", kSumBlock);
  for (std::size_t t = 0; t + 1 < sim.thread_share_cuts().size(); ++t)
    std::printf(" %ld", sim.thread_share_cuts()[t + 1] - sim.thread_share_cuts()[t]);
  std::printf("\n");
  const Simulation::HeadstartCounts h = sim.headstart_counts();
  std::printf("head start: %.1f pairs per step ahead, all threads together (%ld passes undone by a rebuild)\n",
              static_cast<double>(h.pairs) / static_cast<double>(steps + 100), h.undone);
  {
    const auto& c = sim.contacts();
    std::vector<long> gap;
    for (std::size_t k = 0; k < c.size(); ++k) gap.push_back(static_cast<long>(c.second[k]) - static_cast<long>(c.first[k]));
    std::sort(gap.begin(), gap.end());
    if (!gap.empty())
      std::printf("partner id gap: median %ld, 90%% %ld, max %ld\n", gap[gap.size() / 2], gap[gap.size() * 9 / 10], gap.back());
  }
  return 0;
}
