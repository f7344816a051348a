// Looking at a state outside dragsim: export any state (a checkpoint, or a run replayed to
// any step) as a LAMMPS data file, CSV or legacy VTK.
#pragma once
#include <string>

namespace dragsim {

// SOURCE is a checkpoint file, or a run directory with `step` (>= 0) to replay to.
// FORMAT is "lammps", "csv" or "vtk"; empty: from the extension of `out` (.data, .csv, .vtk).
int export_command(const std::string& source, long step, const std::string& out, std::string format);

}  // namespace dragsim
