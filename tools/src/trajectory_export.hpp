// A window of a run as a trajectory for other tools, from one replay pass: GSD (HOOMD schema:
// gsd, OVITO, freud), H5MD 1.1 (MDAnalysis, h5py) or a ParaView series (.pvd with one .vtp
// of the bodies and one of the force chains a frame). The states written are the replayed
// states, bit for bit where the format holds doubles.
#pragma once
#include <string>

#include "replay/observer.hpp"

namespace dragsim {

enum class TrajectoryFormat { gsd, h5md, pvd };

// The body types every format uses: 0 "small" and 1 "large" grains (a grain larger than the
// smallest grain is large), 2 "tracer" (body 0 when the scene has one; listed either way).
inline constexpr const char* kBodyTypeNames[] = {"small", "large", "tracer"};

// Replays the run directory `dir` once over the window and writes every sampled state to
// `out`. Nothing appears under `out` (or, for .pvd, its frames folder) until all is written.
// Refuses (InputError, before the replay) an output folder that is missing or not writable,
// and a .pvd's frames folder that holds files no export wrote.
void export_trajectory(const std::string& dir, const SampleSteps& window, const std::string& out,
                       TrajectoryFormat format);

}  // namespace dragsim
