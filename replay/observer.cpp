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
  // Only steps the runs had: a window past a run's end would invent a trajectory. Every run
  // is checked before the first is replayed, so a bad ensemble costs no replay.
  for (const std::string& dir : dirs) {
    const RunDirectory run(dir);
    if (!fs::exists(run.record())) continue;  // replay_to names what is missing
    const long last = run.read_record().target_step;
    if (to > last)
      throw InputError("the window ends at step " + std::to_string(to) + ", beyond the run's last step " +
                       std::to_string(last) + " (" + run.record().string() + ")");
  }
  for (const std::string& dir : dirs) {
    ReplayedState r = replay_to(dir, from, threads, true);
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
