// Drag-law sweeps: phi x F_ex (or x V) x seed (x grain friction) from one manifest, run by a local
// pool of worker processes or as Slurm job arrays, resumable, into one results table that
// `collect` rebuilds the same from the run directories, whoever ran them. Each (phi, seed) packing is
// made once (a --steps 0 run) and every grid point branches from it.
#pragma once
#include <string>

namespace dragsim {

// MANIFEST.toml:
//   [sweep]
//   scenario = "base.toml"      # relative to the manifest
//   out = "sweep"               # output folder, relative to the manifest
//   phi = [0.76, 0.80]
//   force = [0.2, 0.5]         # F_ex values; or, instead, velocity = [0.1, 0.2]: velocity-driven
//                              # runs (tracer.drive = "velocity"), named _V<v> instead of _F<f>
//   seed = [1, 2]
//   friction = [0.0, 0.2]       # grains.mu_s values; optional (default: the scenario's)
//   steps = 100000
//   set = ["box.lx=60"]         # optional overrides for every run
struct SweepOptions {
  std::string manifest;
  int workers = 2;
  bool collect = false;      // only gather the finished runs into the table
  std::string task;          // run one job of the full list: "packing:K" or "point:K"
  std::string emit_slurm;    // write a script that submits the sweep as Slurm job arrays
};

int sweep_command(const SweepOptions& options);

// The manifest's output folder (sweep.out, relative to the manifest), checked as a sweep checks it.
std::string sweep_output_dir(const std::string& manifest);

}  // namespace dragsim
