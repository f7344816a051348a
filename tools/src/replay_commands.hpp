// Offline tools over a run directory: replay (any step, exactly), audit (every checkpoint
// interval re-run and compared) and inspect (what a file is and holds).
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

// The first step at or after `now` of a window that samples steps from, from + every, ...
// (the analyses then advance() from one sample to the next: one thread team per stretch).
inline long first_sampled_step(long now, long from, long every) {
  return now <= from ? from : from + (now - from + every - 1) / every * every;
}

// read_checkpoint, with damage reported as bad input (exit code 2).
Checkpoint read_checkpoint_or_input_error(const std::string& path);

// Restores the nearest checkpoint at or before `step`, re-simulates to it, writes the state
// as a checkpoint-format HDF5 file at `out`. Returns the exit code.
int replay_command(const std::string& dir, long step, const std::string& out, int threads);

// Re-runs every checkpoint interval, comparing the digests of checkpoints and of the event
// stream along the way. 0: all match; 1: divergence (the first step is named); 2: files
// damaged or from a build that cannot replay them bitwise.
int audit_command(const std::string& dir, int threads);

// Prints a checkpoint's or an event stream's header, fingerprint, step range and digest,
// recognising the file by its magic bytes.
int inspect_command(const std::string& path);

}  // namespace dragsim
