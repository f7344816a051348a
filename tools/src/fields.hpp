// Coarse-grained fields in the tracer's frame (the paper's Fig. 2): density, area
// fraction, velocity, granular temperature, and kinetic and contact stress on a square grid
// around the tracer, averaged over the samples of a replayed window of a run.
#pragma once
#include <string>
#include <vector>

namespace dragsim {

struct FieldOptions {
  long from = 0, to = 0;     // the window [from, to] of the run, in steps
  long every = 100;          // steps between samples
  double bin = 2.0;          // bin side, d (a few grains per bin)
  double half_width = 25.0;  // the grid covers [-half_width, half_width]^2 around the tracer
  int threads = 1;
};

// Replays each run over the window (several runs: an ensemble of seeds, averaged together)
// and writes FIRST_DIR/fields/fields_<from>_<to>.{h5,xmf,json} (and a PNG when matplotlib
// is there). Returns the exit code.
int fields_command(const std::vector<std::string>& dirs, const FieldOptions& options);

}  // namespace dragsim
