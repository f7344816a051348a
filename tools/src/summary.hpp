// summary.json: the run's results, computed from the whole of tracer.csv (so a resumed
// run's summary equals the unbroken run's, timing aside) and the final state.
#pragma once
#include <string>

#include "engine/simulation.hpp"
#include "checkpoint/run_directory.hpp"
#include "checkpoint/scenario.hpp"

namespace dragsim {

struct LoopStats {
  long steps = 0;            // steps run by this process
  double seconds = 0.0;      // wall time of its step loop
  double compression_ratio = 0.0;  // raw state bytes over the last checkpoint's size
};

// Writes DIR/summary.json; returns the human-readable result lines.
std::string write_summary(const Simulation& sim, const Scenario& scenario, const RunDirectory& dir,
                          const RunRecord& record, const LoopStats& stats);

}  // namespace dragsim
