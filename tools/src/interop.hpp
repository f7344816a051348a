// Looking at a state outside dragsim: export any state (a checkpoint, or a run replayed to
// any step) as a LAMMPS data file, CSV or legacy VTK, and rebuild the contact network at any
// step (force chains) with its coordination number and force distribution.
#pragma once
#include <string>

namespace dragsim {

// SOURCE is a checkpoint file, or a run directory with `step` (>= 0) to replay to.
// FORMAT is "lammps", "csv" or "vtk"; empty: from the extension of `out` (.data, .csv, .vtk).
int export_command(const std::string& source, long step, const std::string& out, std::string format);

// Writes DIR/chains/step_K.{h5,vtk,csv,json} (and .png when matplotlib is available): every
// touching pair with its normal and tangential force, rebuilt by replay from the nearest
// checkpoint before step K. Equal, bitwise, to a force-chain frame the live run wrote at K.
int chains_command(const std::string& dir, long step, int threads);

}  // namespace dragsim
