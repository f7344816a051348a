// Surface flow and pressure round the tracer (the paper's Fig. 3): u_r(theta) and
// u_theta(theta) of the grains in the ring D/2 + d/2 < r < D/2 + d, the separation angle
// theta0 with a bootstrap error, and the contact pressure p(theta) on the tracer beside the
// potential-flow pressure. Several run directories (seeds) form an ensemble.
#pragma once
#include <string>
#include <vector>

namespace dragsim {

struct SurfaceOptions {
  long from = 0, to = 0;
  long every = 100;
  int bins = 36;  // over [0, pi] after folding about the axis
  std::string out;  // output stem; default DIR/surface/surface_<from>_<to> of the first run
};

int surface_command(const std::vector<std::string>& dirs, const SurfaceOptions& options);

}  // namespace dragsim
