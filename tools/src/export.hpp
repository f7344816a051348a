// Looking at a state outside dragsim: export any state (a checkpoint, or a run replayed to
// any step) as a LAMMPS data file, CSV or legacy VTK; or a window of a run, replayed once, as
// a trajectory (GSD, H5MD or a ParaView series: trajectory_export.hpp).
#pragma once
#include <string>

namespace dragsim {

// The steps from, from + every, ... up to `to` of a trajectory; -1: not given (every then 100).
struct ExportWindow {
  long from = -1, to = -1, every = -1;
  bool given() const { return from >= 0 || to >= 0 || every >= 0; }
};

// SOURCE is a checkpoint file, or a run directory with `step` (>= 0) to replay to, or a run
// directory with a window (a trajectory). FORMAT is "lammps", "csv" or "vtk" for a state,
// "gsd", "h5md" or "pvd" for a trajectory; empty: from the extension of `out` (.data, .csv,
// .vtk; .gsd, .h5md, .pvd).
int export_command(const std::string& source, long step, const std::string& out, std::string format,
                   const ExportWindow& window = {});

}  // namespace dragsim
