// The yield force measured directly (`dragsim yield`): for each density, a flowing state is
// branched at lower forces and each branch is classified as stuck or flowing after a stated
// time; bisection narrows the bracket [largest stuck F, smallest flowing F] around F0. Every
// probe is an ordinary run directory (resumable, auditable). The paper instead extrapolates
// V(F) to V = 0; that estimate (`dragsim fit`'s per-density fit) is reported beside.
#pragma once
#include <string>
#include <vector>

namespace dragsim {

struct YieldOptions {
  std::vector<std::string> sources;  // sweep manifests or folders of runs (or run directories)
  std::string out;                   // probes and yield.{json,csv}; default: FIRST_SOURCE_DIR/yield_probes
  double tolerance = 0.01;           // stop when the bracket is this narrow (k_n d)
  double probe_tau = 100.0;          // each probe runs this long after its branch point
  double window_tau = 20.0;          // and is classified on its last this-many tau
  double stuck_speed = 0.005;        // stuck: the tracer's mean speed over the window below this (d/tau)
  // Still decelerating: the window this much slower than the one before. 5%, not more: on the
  // paper's bed near jamming probes slowing by 10-15% per 20 tau still settled later.
  double decel = 0.05;
  int max_extensions = 4;            // a decelerating probe runs on by probe_tau at most this often
  int workers = 2;                   // probes at once (one per density)
  double v_low = 0.1, v_high = 0.3;  // the extrapolation's fit window in V, as `dragsim fit`
};

// A probe's verdict from its tracer samples: the mean of -(v_x - u_x), the tracer's speed
// through the bed (the drive pulls along -x; u_x is the grains' centre-of-mass velocity, which
// drifts when walls and plate cannot hold the pull), over the last `window_steps` steps and
// over the window before it. Stuck: the last window's
// speed is below `stuck_speed`. Decelerating: not stuck, and more than `decel` (a fraction)
// slower than the window before; such a probe has not decided yet and is run on.
struct ProbeVerdict {
  double window_speed = 0.0, previous_speed = 0.0;
  long samples = 0;
  bool stuck = false, decelerating = false;
};
ProbeVerdict classify_probe(const std::string& run_dir, long window_steps, double stuck_speed, double decel);

// One density's bisection: F = 0 is taken as stuck (no pull) and the source run's force as
// flowing; each probe at the midpoint replaces the end of its class.
struct Bracket {
  double stuck = 0.0, flowing = 0.0;  // the largest stuck and the smallest flowing force
  double width() const { return flowing - stuck; }
  double midpoint() const { return 0.5 * (stuck + flowing); }
};

int yield_command(const YieldOptions& options);

}  // namespace dragsim
