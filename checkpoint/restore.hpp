// Back from a checkpoint to a running engine: the one place that does it, for resume,
// branch, replay, audit and export alike. Restoring never evaluates forces, so the next
// step is bitwise the step the saved run would have taken.
#pragma once
#include <string>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/scenario.hpp"
#include "engine/simulation.hpp"

namespace dragsim {

// read_checkpoint, with damage reported as bad input (exit code 2).
Checkpoint read_checkpoint_or_input_error(const std::string& path);

// The resolved scenario the checkpoint was run with; `origin` (the file) names it in errors.
Scenario stored_scenario(const Checkpoint& checkpoint, const std::string& origin);

// The engine at the checkpoint's step under `model`: the stored scenario's, or the changed
// one of a branch or a resume. Throws CheckpointError naming `origin` when the saved state
// does not fit the model.
Simulation restore_simulation(Checkpoint checkpoint, const Model& model, int threads, const std::string& origin);
// The same under the stored scenario's own model.
Simulation restore_simulation(Checkpoint checkpoint, int threads, const std::string& origin);

}  // namespace dragsim
