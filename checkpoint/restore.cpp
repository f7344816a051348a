#include "checkpoint/restore.hpp"

#include <stdexcept>
#include <utility>

#include "checkpoint/errors.hpp"

namespace dragsim {

Checkpoint read_checkpoint_or_input_error(const std::string& path) {
  try {
    return read_checkpoint(path);
  } catch (const CheckpointError& e) {
    throw InputError(e.what());
  }
}

Scenario stored_scenario(const Checkpoint& checkpoint, const std::string& origin) {
  Scenario scenario;
  scenario.apply_text(checkpoint.meta.scenario_toml, origin + " (stored scenario)");
  return scenario;
}

Simulation restore_simulation(Checkpoint checkpoint, const Model& model, int threads, const std::string& origin) {
  try {
    return Simulation::restore(model, std::move(checkpoint.state), checkpoint.meta.has_tracer, threads);
  } catch (const std::invalid_argument& e) {
    throw CheckpointError(origin + " does not restore: " + e.what());
  }
}

Simulation restore_simulation(Checkpoint checkpoint, int threads, const std::string& origin) {
  const Model model = stored_scenario(checkpoint, origin).model();
  return restore_simulation(std::move(checkpoint), model, threads, origin);
}

}  // namespace dragsim
