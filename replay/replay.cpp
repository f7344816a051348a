// Replay rests on determinism: restoring a checkpoint and stepping reproduces the original
// run bit for bit, so no dense trajectory is ever stored.
#include "replay/replay.hpp"

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/restore.hpp"
#include "checkpoint/run_directory.hpp"
#include "checkpoint/source_version.hpp"
#include "engine/simulation.hpp"

namespace dragsim {
namespace fs = std::filesystem;

ReplayedState replay_to(const std::string& dir_path, long step, int threads, bool stepped) {
  const RunDirectory dir(dir_path);
  if (!fs::is_directory(dir.root())) throw InputError("run directory " + dir_path + " does not exist");
  // Only states the run had: replaying past its target would invent a trajectory.
  if (fs::exists(dir.record()) && step > dir.read_record().target_step)
    throw InputError("step " + std::to_string(step) + " is beyond the run's last step " +
                     std::to_string(dir.read_record().target_step) + " (" + dir_path + "/run.json)");
  fs::path chosen;
  for (const auto& [s, path] : dir.list_checkpoints())
    if (stepped ? s < step : s <= step) chosen = path;
  if (chosen.empty())
    throw InputError("no checkpoint " + std::string(stepped ? "before" : "at or before") + " step " +
                     std::to_string(step) + " in " + dir.checkpoints().string() +
                     (stepped ? " (forces need at least one replayed step)" : ""));
  Checkpoint ckpt = read_checkpoint_or_input_error(chosen.string());
  if (arithmetic_contract(ckpt.meta.fingerprint) != arithmetic_contract(build_fingerprint()))
    std::fprintf(stderr,
                 "warning: %s was written under another arithmetic contract (%s); this build (%s) may not replay "
                 "it bitwise\n",
                 chosen.c_str(), ckpt.meta.fingerprint.c_str(), build_fingerprint().c_str());
  CheckpointMeta meta = ckpt.meta;
  ReplayedState r{restore_simulation(std::move(ckpt), threads, chosen.string()), std::move(meta), chosen.string()};
  r.sim.run(step - r.sim.step_count());
  return r;
}

int replay_command(const std::string& dir_path, long step, const std::string& out, int threads) {
  ReplayedState r = replay_to(dir_path, step, threads);
  CheckpointMeta meta = r.from_meta;
  meta.step = r.sim.step_count();
  meta.state_digest = r.sim.state_digest();
  meta.fingerprint = build_fingerprint();
  meta.events_offset = 0;
  nlohmann::ordered_json provenance = nlohmann::ordered_json::parse(r.from_meta.provenance.empty() ? "{}" : r.from_meta.provenance,
                                                           nullptr, false);
  if (!provenance.is_object()) provenance = nlohmann::ordered_json::object();  // unreadable: start afresh
  provenance["replayed_from"] = fs::absolute(r.from_path).string();
  provenance["source_version"] = source_version();  // of this build, which wrote the file
  meta.provenance = provenance.dump();
  try {
    write_checkpoint(out, r.sim.snapshot(), meta);
  } catch (const CheckpointError& e) {
    throw RunFailure(e.what());
  }
  std::printf("replayed %s from step %ld to %ld: digest %s, written to %s\n", dir_path.c_str(), r.from_meta.step,
              r.sim.step_count(), hex_digest(r.sim.state_digest()).c_str(), out.c_str());
  return 0;
}

}  // namespace dragsim
