#include "replay/observer.hpp"

#include <algorithm>
#include <filesystem>

#include "checkpoint/errors.hpp"
#include "checkpoint/run_directory.hpp"
#include "replay/replay.hpp"

namespace dragsim {
namespace fs = std::filesystem;

long SampleSteps::next(long now) const {
  const long step = now <= from ? from : from + (now - from + every - 1) / every * every;
  return step <= to ? step : kNoStep;
}

long replay_pass(const std::vector<std::string>& dirs, long from, long to, int threads,
                 const std::vector<Observer*>& observers) {
  if (dirs.empty()) throw InputError("give at least one run directory");
  if (to < from) throw InputError("need --to >= --from");
  if (from < 1)
    throw InputError("the window must start at step 1 or later: a sample needs the forces of a replayed step, and "
                     "step 0 has none");
  long stepped = 0;
  auto next_wanted = [&](long now) {
    long next = kNoStep;
    for (const Observer* o : observers) next = std::min(next, o->next_step(now));
    return next;
  };
  for (const std::string& dir : dirs) {
    // Only steps the run had: a window past its end would invent a trajectory.
    const RunDirectory run(dir);
    if (fs::exists(run.record()) && to > run.read_record().target_step)
      throw InputError("the window ends at step " + std::to_string(to) + ", beyond the run's last step " +
                       std::to_string(run.read_record().target_step) + " (" + run.record().string() + ")");
    ReplayedState r = replay_to(dir, std::max(from, 1L), threads, true);
    Simulation& sim = r.sim;
    stepped += sim.step_count() - r.from_meta.step;
    for (Observer* o : observers) o->begin_run(dir, sim, r.from_path);
    for (long step = next_wanted(sim.step_count()); step <= to; step = next_wanted(step + 1)) {
      if (step > sim.step_count()) {
        stepped += step - sim.step_count();
        sim.advance(step - sim.step_count());
      }
      for (Observer* o : observers)
        if (o->next_step(step) == step) o->observe(dir, sim);
    }
    for (Observer* o : observers) o->end_run(dir);
  }
  return stepped;
}

}  // namespace dragsim
