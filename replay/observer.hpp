// One replay pass, many analyses (ARCHITECTURE.md "Replay": observers share one pass). Each
// run of an ensemble is replayed once over the window; at every step that some observer
// wants, the engine stops and every observer that wants that step looks at it.
#pragma once
#include <limits>
#include <string>
#include <vector>

#include "engine/simulation.hpp"

namespace dragsim {

constexpr long kNoStep = std::numeric_limits<long>::max();

// The steps from, from + every, ... up to `to`.
struct SampleSteps {
  long from = 0, to = 0, every = 100;
  // The first such step at or after `now`, or kNoStep.
  long next(long now) const;
};

class Observer {
 public:
  virtual ~Observer() = default;
  // The first step at or after `now` that this observer wants (kNoStep: none).
  virtual long next_step(long now) const = 0;
  // A run begins: `sim` is its replayed engine, `replayed_from` the checkpoint it came from.
  // Throws InputError when the run does not suit the analysis (no tracer, say).
  virtual void begin_run(const std::string& dir, const Simulation& sim, const std::string& replayed_from) {
    (void)dir, (void)sim, (void)replayed_from;
  }
  // The engine at a wanted step: complete, with the forces of that step's evaluation.
  virtual void observe(const std::string& dir, const Simulation& sim) = 0;
  virtual void end_run(const std::string& dir) { (void)dir; }
};

// Replays each run over [from, to] (from >= 1) from its nearest checkpoint strictly before
// `from` (the forces need one replayed step) and feeds the observers, advancing from one wanted
// step to the next in one stretch. Returns how many steps each run was stepped, summed.
long replay_pass(const std::vector<std::string>& dirs, long from, long to, int threads,
                 const std::vector<Observer*>& observers);

}  // namespace dragsim
