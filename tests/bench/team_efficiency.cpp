// The two-thread team's parallel efficiency, measured so that the host's drift cancels:
// one process holds five engines of the same scene and steps them in turn, in rounds of
// short blocks (200 steps, 30-60 ms):
//   1. the team of two threads (pinned to cores 0 and 1);
//   2. one thread pinned to core 0;
//   3. one thread pinned to core 1;
//   4. the ceiling: two one-thread engines at once, one pinned to each core.
// Each round gives efficiency = (1/T2) / (1/T0 + 1/T1) and ceiling = (1/C0 + 1/C1) /
// (1/T0 + 1/T1), from blocks a few tens of ms apart. bench.sh's separate runs are seconds
// apart, and on this VM a vCPU's speed moves by 1.5x over seconds, so their ratios read the
// host as much as the code.
// Known biases, each small: after a team block libgomp's worker spins a while on core 1
// (so core 0's block comes next); in the ceiling's block the engine that ends first leaves
// the other alone for its tail; pair_kernel=avx512 is the automatic kernel on this CPU.
// Each round also times a spun two-thread barrier between the pinned threads: on this VM
// its round trip moves with where the host puts the two vCPUs (about 0.03 us near, 0.16 us
// far), and the team's efficiency moves with it (tests/bench/profile.md).
// Every block steps as `dragsim run` steps: advances of 100 steps (samples every 10, the
// contact changes listed) and the stability scan (Simulation::health) after each. The
// event stream's writing and tracer.csv are left out: they are the same work for any team.
//   [DRAGSIM_TEAM_B=pass_chunk=N|pair_kernel=NAME|headstart=on|off] dragsim_team_efficiency SCENARIO.toml [INITIAL|-] [rounds] [steps per block]
#include <pthread.h>
#include <sched.h>

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <thread>
#include <vector>

#include "checkpoint/scenario.hpp"
#include "engine/simulation.hpp"
#include "tests/bench/quantile.hpp"
#include "tests/bench/spun_barrier.hpp"
#include "tools/src/scene_setup.hpp"

using namespace dragsim;

namespace {

using Clock = std::chrono::steady_clock;

void pin_to(int cpu) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  if (pthread_setaffinity_np(pthread_self(), sizeof set, &set) != 0) {
    std::fprintf(stderr, "cannot pin a thread to core %d\n", cpu);
    std::exit(1);
  }
}

// `steps` steps as the run driver takes them; returns the seconds.
double block(Simulation& sim, long steps, double overlap_limit) {
  const auto t0 = Clock::now();
  for (long done = 0; done < steps; done += 100) {
    sim.advance(std::min(100L, steps - done), StepEnd::complete, 10);
    if (sim.health(overlap_limit).non_finite_body != StateHealth::kNone) {
      std::fprintf(stderr, "the scene blew up\n");
      std::exit(1);
    }
  }
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// The round trip of a barrier spun on by the two pinned team threads, in us (as
// tests/bench/barrier_latency.cpp and engine/team_barrier.hpp spin).
double barrier_round_trip_us() {
  const int n = 20000;
  std::atomic<int> count{0}, sense{0};
  double seconds = 0.0;
#pragma omp parallel num_threads(2)
  {
    pin_to(omp_get_thread_num());
#pragma omp barrier
    const auto t0 = Clock::now();
    spun_barriers(n, count, sense);
    if (omp_get_thread_num() == 0) seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  }
  return 1e6 * seconds / n;
}


}  // namespace

int main(int argc, char** argv) try {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s SCENARIO.toml [INITIAL|-] [rounds] [steps per block]\n", argv[0]);
    return 2;
  }
  if (std::thread::hardware_concurrency() < 2) {
    std::fprintf(stderr, "needs two cores\n");
    return 77;
  }
  const Scenario scenario = Scenario::from_file(argv[1]);
  const std::string initial = argc > 2 && std::string(argv[2]) != "-" ? argv[2] : "";
  const int rounds = argc > 3 ? std::atoi(argv[3]) : 30;
  const long steps = argc > 4 ? std::atol(argv[4]) : 200;
  if (rounds < 1 || steps < 1) {
    std::fprintf(stderr, "rounds and steps per block must be at least 1\n");
    return 2;
  }
  const SceneSetup setup = build_scene(scenario, initial);
  const Model model = scenario.model();
  double small = 1e300;
  for (std::size_t i = setup.has_tracer ? 1 : 0; i < setup.bodies.size(); ++i)
    small = std::min(small, 2.0 * setup.bodies.radius[i]);
  const double limit = 0.5 * small;
  const double n = static_cast<double>(setup.bodies.size());

  std::vector<Simulation> engines;
  // DRAGSIM_TEAM_B=pass_chunk=N, pair_kernel=NAME or headstart=on|off adds a second team with that setting,
  // stepped beside the first in every round (in turn first and second): an A/B in the same
  // minutes. Two instances of one engine differ by about 2% in speed (where their arrays
  // lie), so the two teams swap roles every other round.
  const char* variant = std::getenv("DRAGSIM_TEAM_B");
  const bool with_b = variant != nullptr;
  const std::string b_setting = with_b ? variant : "";
  const std::string b_key = b_setting.substr(0, b_setting.find('=')),
                    b_value = b_setting.find('=') == std::string::npos ? "" : b_setting.substr(b_setting.find('=') + 1);
  auto known_kernel = [](const std::string& name) {
    try {
      (void)parse_pair_kernel(name.c_str());
      return true;
    } catch (const std::exception&) {
      return false;
    }
  };
  if (with_b && !((b_key == "pass_chunk" && std::atol(b_value.c_str()) > 0) || (b_key == "pair_kernel" && known_kernel(b_value)) ||
                 (b_key == "headstart" && (b_value == "on" || b_value == "off")))) {
    std::fprintf(stderr, "DRAGSIM_TEAM_B: '%s' is not pass_chunk=BLOCKS, pair_kernel=scalar|avx2|avx512 or headstart=on|off\n", variant);
    return 2;
  }
  auto set_variant = [&](Simulation& e, bool on) {
    if (b_key == "pass_chunk") e.set_pass_chunk(on ? std::atol(b_value.c_str()) : Simulation::kDefaultPassChunkBlocks);
    if (b_key == "pair_kernel") e.set_pair_kernel(on ? parse_pair_kernel(b_value.c_str()) : PairKernel::automatic);
    if (b_key == "headstart") e.set_headstart(on ? b_value == "on" : true);
  };
  engines.reserve(6);
  for (int threads : {2, 1, 1, 1, 1, 2}) engines.emplace_back(model, setup.bodies, setup.has_tracer, threads);
  Simulation& other_team = engines[5];
  std::vector<double> eff_b;
  for (Simulation& e : engines) e.list_contact_changes(true);
  Simulation &team = engines[0], &core0 = engines[1], &core1 = engines[2], &both0 = engines[3], &both1 = engines[4];
  auto pin_team = [] {
#pragma omp parallel num_threads(2)
    pin_to(omp_get_thread_num());
  };
  // Warm every engine (first rebuilds, the balancer's first windows).
  pin_team();
  block(team, 500, limit);
  if (with_b) block(other_team, 500, limit);
  pin_to(0);
  for (int e = 1; e < 5; ++e) block(engines[static_cast<std::size_t>(e)], 500, limit);

  std::vector<double> eff, ceiling, t0s, t1s, t2s, trips;
  std::printf("round  team ns  core 0 ns  core 1 ns  both ns (0, 1)  efficiency  ceiling  barrier us\n");
  for (int r = 0; r < rounds; ++r) {
    const double trip = barrier_round_trip_us();  // pins the main thread to core 0, libgomp's worker to core 1
    const bool swap = with_b && (r / 2) % 2 == 1, b_first = with_b && r % 2 == 1;
    Simulation& a = swap ? other_team : team;
    Simulation& b = swap ? team : other_team;
    if (with_b) {
      set_variant(a, false);
      set_variant(b, true);
    }
    double t2b = b_first ? block(b, steps, limit) : 0.0;
    const double t2 = block(a, steps, limit);
    if (with_b && !b_first) t2b = block(b, steps, limit);
    pin_to(0);
    const double t0 = block(core0, steps, limit);
    pin_to(1);
    const double t1 = block(core1, steps, limit);
    double c0 = 0.0, c1 = 0.0;
    {
      std::thread other([&] {
        pin_to(1);
        c1 = block(both1, steps, limit);
      });
      pin_to(0);
      c0 = block(both0, steps, limit);
      other.join();
    }
    const double sum = 1.0 / t0 + 1.0 / t1;
    eff.push_back((1.0 / t2) / sum);
    if (with_b) eff_b.push_back((1.0 / t2b) / sum);
    ceiling.push_back((1.0 / c0 + 1.0 / c1) / sum);
    const double per = 1e9 / (static_cast<double>(steps) * n);
    t0s.push_back(t0 * per);
    t1s.push_back(t1 * per);
    t2s.push_back(t2 * per);
    trips.push_back(trip);
    std::printf("%5d  %7.2f  %9.2f  %9.2f  %6.2f %6.2f  %10.3f  %7.3f  %10.3f", r, t2 * per, t0 * per, t1 * per, c0 * per,
                c1 * per, eff.back(), ceiling.back(), trip);
    if (with_b) std::printf("  B %.3f", eff_b.back());
    std::printf("\n");
  }

  std::vector<double> over;
  for (std::size_t r = 0; r < eff.size(); ++r) over.push_back(eff[r] / ceiling[r]);
  std::printf("efficiency median %.3f (quartiles %.3f-%.3f) of %d rounds of %ld steps; ceiling median %.3f; "
              "efficiency over the ceiling median %.3f; ns medians: team %.2f, core 0 %.2f, core 1 %.2f; "
              "barrier round trip median %.3f us\n",
              median(eff), quantile(eff, 0.25), quantile(eff, 0.75), rounds, steps, median(ceiling), median(over),
              median(t2s), median(t0s), median(t1s), median(trips));
  if (with_b) {
    std::vector<double> ratio;
    for (std::size_t r = 0; r < eff.size(); ++r) ratio.push_back(eff[r] / eff_b[r]);
    std::printf("B (%s): efficiency median %.3f; the team over B, per round: median %.3f (quartiles %.3f-%.3f)\n", variant,
                median(eff_b), median(ratio), quantile(ratio, 0.25), quantile(ratio, 0.75));
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "dragsim_team_efficiency: %s\n", e.what());
  return 1;
}
