// summary.json: the run's results, computed from the whole of tracer.csv (so a resumed
// run's summary equals the unbroken run's, timing aside) and the final state.
#pragma once
#include <cstddef>
#include <string>
#include <vector>

#include "engine/simulation.hpp"
#include "checkpoint/run_directory.hpp"
#include "checkpoint/scenario.hpp"

namespace dragsim {

struct LoopStats {
  long steps = 0;            // steps run by this process
  double seconds = 0.0;      // wall time of its step loop
  double compression_ratio = 0.0;  // raw state bytes over the last checkpoint's size
};

// tracer.motion: the share of samples from `begin` on with the tracer at rest (speed below
// rest_threshold, held by static friction). Under 10%: "flowing"; over 90%: "stuck"; from 10%
// to 90% inclusive: "stick-slip"; no samples: "unknown" with a NaN share.
struct Motion {
  std::string name;
  double resting_fraction = 0.0;
};
Motion classify_motion(const std::vector<double>& speed, std::size_t begin, double rest_threshold);

// The steady window's first sample: MSER-5 on the series that settles, the tracer speed
// (lab, -vx) under a force drive, the drag (fx_contact) under a velocity drive, whose
// speed is prescribed and constant. `series` names the one used.
struct SteadyWindow {
  std::size_t begin = 0;
  const char* series = "";
};
SteadyWindow steady_window(const std::vector<double>& speed, const std::vector<double>& drag, bool velocity_drive);

// momentum_balance: time means from `begin` on of the x-forces on the whole bed (F_ex along -x,
// the walls' tangential force, the plate's friction), which sum to zero in a steady state, and
// a flag that is "ok" or names why the bed is not steady.
struct MomentumBalance {
  double f_ex = 0.0, wall_x = 0.0, plate_x = 0.0, residual_x = 0.0;
  std::string flag;
};
// fex: the applied force (0 when the tracer is velocity-driven); plate_capacity: mu g sum m,
// the most the plate can take; the walls take x-momentum only if they exist and have friction.
MomentumBalance momentum_balance(const std::vector<double>& wall_fx, const std::vector<double>& plate_fx,
                                 std::size_t begin, double fex, double plate_capacity, bool has_walls,
                                 double wall_friction);

// Writes DIR/summary.json; returns the human-readable result lines.
std::string write_summary(const Simulation& sim, const Scenario& scenario, const RunDirectory& dir,
                          const RunRecord& record, const LoopStats& stats);

}  // namespace dragsim
