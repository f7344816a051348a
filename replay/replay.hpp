// Replay: any state of a finished run, exactly, from the nearest checkpoint and the
// deterministic engine (ARCHITECTURE.md "Replay"). Never alters a run's files.
#pragma once
#include <string>

#include "checkpoint/checkpoint.hpp"
#include "engine/simulation.hpp"

namespace dragsim {

// The exact state at `step` of a run: the nearest checkpoint at or before it (strictly
// before with `stepped`, so that the last force evaluation exists) restored and stepped on.
struct ReplayedState {
  Simulation sim;
  CheckpointMeta from_meta;  // the checkpoint it started from
  std::string from_path;
};
ReplayedState replay_to(const std::string& dir, long step, int threads, bool stepped = false);

// Restores the nearest checkpoint at or before `step`, re-simulates to it, writes the state
// as a checkpoint-format HDF5 file at `out`. Returns the exit code.
int replay_command(const std::string& dir, long step, const std::string& out, int threads);

}  // namespace dragsim
