// run, resume and branch: set a run directory up, build or restore the engine, and hand
// it to drive_run.
#include "tools/src/run_command.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <optional>
#include <sstream>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/restore.hpp"
#include "checkpoint/source_version.hpp"
#include "engine/simulation.hpp"
#include "replay/replay.hpp"
#include "tools/src/initial_state.hpp"
#include "tools/src/run_driver.hpp"
#include "tools/src/scene_setup.hpp"
#include "tools/src/summary.hpp"
#include "tools/src/tracer_log.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

// Creates a fresh run directory, or refuses an existing one unless forced. `inputs` are
// files the command still has to read: --force never deletes them with the directory.
void prepare_directory(const fs::path& out, bool force, const std::vector<std::string>& inputs = {}) {
  if (fs::exists(out) && !force)
    throw InputError("output directory " + out.string() + " exists; choose another or pass --force to overwrite");
  std::error_code ec;
  if (fs::exists(out)) {
    // --force replaces a dragsim run directory (or an empty one) and nothing else: never a
    // directory of other files, the working directory or one above it.
    const fs::path target = fs::weakly_canonical(out, ec), here = fs::weakly_canonical(fs::current_path(), ec);
    const bool encloses_here = std::mismatch(target.begin(), target.end(), here.begin(), here.end()).first == target.end();
    const bool run_dir = fs::exists(out / "run.json") || (fs::is_directory(out) && fs::is_empty(out));
    if (encloses_here || !run_dir)
      throw InputError("--force replaces only a dragsim run directory (one with run.json) or an empty one; " +
                       out.string() + (encloses_here ? " is or contains the working directory" : " is neither"));
    for (const std::string& input : inputs) {
      const fs::path in = fs::weakly_canonical(input, ec);
      if (std::mismatch(target.begin(), target.end(), in.begin(), in.end()).first == target.end())
        throw InputError("--force would delete " + input + ", which this command reads: it lies inside " +
                         out.string() + "; copy it elsewhere first or choose another output directory");
    }
    fs::remove_all(out, ec);  // start clean: no stale checkpoints or events
  }
  fs::create_directories(out, ec);
  if (ec || !fs::is_directory(out))
    throw InputError("cannot create output directory " + out.string() + ": " +
                     (ec ? ec.message() : std::string("not a directory")));
  const fs::path probe = out / ".write_test";
  std::FILE* f = std::fopen(probe.c_str(), "w");
  if (!f) throw InputError("output directory " + out.string() + " is not writable");
  std::fclose(f);
  fs::remove(probe, ec);
}

// Builds the start state of a run (a packing or --initial), removing the directory again
// if the input turns out to be bad, so the same command can simply be re-run.
SceneSetup build_or_clean(const Scenario& scenario, const std::string& initial, const fs::path& out) {
  try {
    return build_scene(scenario, initial);
  } catch (...) {
    std::error_code ec;
    fs::remove_all(out, ec);
    throw;
  }
}

nlohmann::json describe(const SceneSetup& setup) {
  return {{"source", setup.source}, {"fire_iterations", setup.packing_iterations},
          {"largest_overlap", setup.packing_overlap}, {"seconds", setup.packing_seconds},
          {"removed_by_tracer", setup.removed_by_tracer}};
}

void announce(Logger& say, const SceneSetup& setup, const Model& model, bool from_file) {
  const AreaFraction phi = area_fraction(setup.bodies, setup.has_tracer, model.box_x, model.box_y);
  std::ostringstream m;
  m << "scene: " << setup.grains << " grains" << (setup.has_tracer ? " + tracer" : "") << " in " << model.box_x
    << " x " << model.box_y << ", phi = " << phi.nominal << " (free area " << phi.free_area << "), from "
    << setup.source;
  if (setup.packing_iterations) m << " (" << setup.packing_iterations << " FIRE iterations, " << setup.packing_seconds << " s)";
  m << ", largest overlap " << setup.packing_overlap;
  say(m.str());
  if (from_file && setup.has_tracer)
    say("removed " + std::to_string(setup.removed_by_tracer) + " grains that overlapped the tracer's disk");
  if (setup.packing_overlap > 0.1)
    say("warning: heavy initial overlaps (largest " + std::to_string(setup.packing_overlap) +
        " d): the first steps release their elastic energy as motion");
}

// Keys a branch may not change: the saved state fixes them.
const char* const kFixedByState[] = {"box.lx", "box.ly", "box.y_boundary", "grains.phi", "grains.count",
                                     "grains.small_diameter", "grains.large_diameter", "tracer.diameter",
                                     "tracer.mass", "run.seed"};

}  // namespace

int run_command(const RunOptions& options) {
  Scenario scenario = Scenario::from_file(options.scenario_path);
  scenario.apply_overrides(options.overrides);
  if (options.steps >= 0) scenario.set("run.steps", static_cast<std::int64_t>(options.steps));
  if (options.threads >= 1) scenario.set("run.threads", static_cast<std::int64_t>(options.threads));
  const Model model = scenario.model();
  if (!options.initial_file.empty() && !fs::exists(options.initial_file))
    throw InputError("initial state " + options.initial_file + " does not exist");

  const RunDirectory dir(options.out_dir);
  std::vector<std::string> inputs = {options.scenario_path};
  if (!options.initial_file.empty()) inputs.push_back(options.initial_file);
  prepare_directory(dir.root(), options.force, inputs);
  write_file_atomically(dir.scenario(), scenario.to_toml());
  // The record comes first, so that a run stopped while packing is still a run directory
  // that `resume` restarts (from step 0) and `--force` may replace.
  RunRecord record;
  record.source_version = source_version();
  record.target_step = scenario.integer("run.steps");
  record.initial_file = options.initial_file.empty() ? "" : fs::absolute(options.initial_file).string();
  dir.write_record(record);
  Logger say(dir.log());
  SceneSetup setup = build_or_clean(scenario, options.initial_file, dir.root());
  announce(say, setup, model, !options.initial_file.empty());
  record.initial_state = describe(setup);
  dir.write_record(record);
  Simulation sim(model, std::move(setup.bodies), setup.has_tracer, static_cast<int>(scenario.integer("run.threads")));
  return drive_run(sim, scenario, dir, record, DriverOptions{options.quiet, true, 0}, say);
}

// The scenario a resume continues with: the checkpoint's own physics (DIR/scenario.toml is
// an editable copy), with the output settings and thread count of the file or command.
Scenario resumed_scenario(const Checkpoint& ckpt, const Scenario& file, const fs::path& file_path,
                          const fs::path& ckpt_path) {
  Scenario stored = stored_scenario(ckpt, ckpt_path.string());
  for (const std::string& key : Scenario::keys()) {
    // Output settings and speed knobs may change; the event stream must stay one stream.
    const bool free_to_change = (key.rfind("output.", 0) == 0 && key != "output.events") || key == "run.threads" ||
                                key == "run.steps" || key == "run.skin" ||
                                key == "run.adaptive_skin";
    if (file.value_text(key) == stored.value_text(key)) continue;
    if (!free_to_change)
      throw ScenarioError(file_path.string() + " sets " + key + " = " + file.value_text(key) + " but the checkpoint " +
                          ckpt_path.string() + " was run with " + stored.value_text(key) +
                          "; a resume keeps the physics of its checkpoint (use dragsim branch to change it)");
    if (file.has(key)) stored.apply_override(key + "=" + file.value_text(key));
  }
  return stored;
}

int resume_command(const ResumeOptions& options) {
  const RunDirectory dir(options.dir);
  if (!fs::is_directory(dir.root())) throw InputError("run directory " + options.dir + " does not exist");
  RunRecord record = dir.read_record();
  if (!fs::exists(dir.scenario())) throw InputError(dir.scenario().string() + " is missing");
  const Scenario file_scenario = Scenario::from_file(dir.scenario().string());
  if (options.steps >= 0) record.target_step = options.steps;
  Logger say(dir.log());

  // The newest checkpoint that reads back whole and restores to its own digest. Others are
  // named and skipped, never deleted: a file this build cannot read may be fine for another.
  auto all = dir.list_checkpoints();
  for (auto it = all.rbegin(); it != all.rend(); ++it) {
    const fs::path& path = it->second;
    auto skip = [&](const std::string& why) { say("skipping checkpoint " + path.string() + ": " + why); };
    Checkpoint ckpt;
    try {
      ckpt = read_checkpoint(path.string());
    } catch (const CheckpointError& e) {
      skip(e.what());
      continue;
    }
    Scenario scenario = resumed_scenario(ckpt, file_scenario, dir.scenario(), path);
    if (options.threads >= 1) scenario.set("run.threads", static_cast<std::int64_t>(options.threads));
    const int threads = static_cast<int>(scenario.integer("run.threads"));
    if (arithmetic_contract(ckpt.meta.fingerprint) != arithmetic_contract(build_fingerprint()))
      say("warning: " + path.string() + " was written under another arithmetic contract (" + ckpt.meta.fingerprint +
          "); this build (" + build_fingerprint() + ") may not continue it bitwise");
    if (predates_xxh64_digest(ckpt.meta.fingerprint)) {
      skip("it predates the XXH64 state digest of 2026-12-15, so this build cannot check its recorded digest; "
           "its state restores bitwise: continue it with dragsim branch " + path.string() +
           " --out NEW_DIR, or resume it with the build that made it");
      continue;
    }
    const long step = ckpt.meta.step;
    const std::uint64_t digest = ckpt.meta.state_digest, events_offset = ckpt.meta.events_offset;
    std::optional<Simulation> restored;
    try {
      restored.emplace(restore_simulation(std::move(ckpt), scenario.model(), threads, path.string()));
    } catch (const CheckpointError& e) {
      skip(e.what());
      continue;
    }
    Simulation& sim = *restored;
    if (sim.state_digest() != digest) {
      skip("it restores to digest " + hex_digest(sim.state_digest()) + ", not its recorded " + hex_digest(digest));
      continue;
    }
    if (step > record.target_step)
      throw InputError("the run is already at step " + std::to_string(step) + ", beyond the requested " +
                       std::to_string(record.target_step) + "; use dragsim replay for an earlier state");
    if (step == record.target_step) {
      if (fs::exists(dir.summary())) {
        say("the run is already finished: checkpoint at step " + std::to_string(step) + " reaches the target " +
            std::to_string(record.target_step) + "; nothing to do");
        return 0;
      }
      say("the run reached its target (step " + std::to_string(step) + ") but has no summary; writing it");
      { TracerLog cut(dir.tracer_csv(), step); }  // rows past the checkpoint do not count
      say(write_summary(sim, scenario, dir, record, LoopStats{}));
      return 0;
    }
    dir.write_record(record);
    // scenario.toml stays the scenario as run: the checkpoint's physics with this resume's
    // output settings and threads (what every file's scenario_xxh64 is the hash of).
    write_file_atomically(dir.scenario(), scenario.to_toml());
    say("resuming from " + path.string() + " (step " + std::to_string(step) + ", digest " + hex_digest(digest) +
        ") to step " + std::to_string(record.target_step));
    return drive_run(sim, scenario, dir, record, DriverOptions{options.quiet, false, events_offset}, say);
  }
  if (!all.empty())
    throw InputError(std::to_string(all.size()) + " checkpoints in " + dir.checkpoints().string() +
                     ", none usable (see above); refusing to start the run over on top of them. Move them away, "
                     "or start again with run --force");
  if (!record.branched_from.empty())
    throw InputError("no usable checkpoint in " + dir.checkpoints().string() +
                     " and this run is a branch: run the branch command again");
  say("no usable checkpoint: starting again from step 0");
  Scenario scenario = file_scenario;
  if (options.threads >= 1) scenario.set("run.threads", static_cast<std::int64_t>(options.threads));
  const Model model = scenario.model();
  dir.write_record(record);
  SceneSetup setup = build_scene(scenario, record.initial_file);
  announce(say, setup, model, !record.initial_file.empty());
  Simulation sim(model, std::move(setup.bodies), setup.has_tracer, static_cast<int>(scenario.integer("run.threads")));
  return drive_run(sim, scenario, dir, record, DriverOptions{options.quiet, true, 0}, say);
}

int branch_command(const BranchOptions& options) {
  Checkpoint ckpt = read_checkpoint_or_input_error(options.checkpoint);
  const Scenario saved = stored_scenario(ckpt, options.checkpoint);
  Scenario scenario = saved;
  scenario.apply_overrides(options.overrides);
  for (const char* key : kFixedByState)
    if (scenario.value_text(key) != saved.value_text(key))
      throw ScenarioError(std::string("a branch cannot change ") + key + " (from " + saved.value_text(key) + " to " +
                          scenario.value_text(key) + "): the checkpoint's state fixes it");
  if (options.threads >= 1) scenario.set("run.threads", static_cast<std::int64_t>(options.threads));
  const long steps = options.steps >= 0 ? options.steps : scenario.integer("run.steps");
  const Model model = scenario.model();

  if (steps == 0)
    throw ScenarioError("the branch would run 0 steps (run.steps of " + options.checkpoint +
                        " is 0, as for a packing-only run): give --steps N or --set run.steps=N");
  const RunDirectory dir(options.out_dir);
  prepare_directory(dir.root(), options.force, {options.checkpoint});
  write_file_atomically(dir.scenario(), scenario.to_toml());
  Logger say(dir.log());
  RunRecord record;
  record.source_version = source_version();
  record.target_step = ckpt.meta.step + steps;
  record.branched_from = fs::absolute(options.checkpoint).string();
  record.branched_at_step = ckpt.meta.step;
  record.branched_digest = hex_digest(ckpt.meta.state_digest);
  record.initial_state = {{"source", "branch of " + record.branched_from}, {"step", ckpt.meta.step}};
  dir.write_record(record);
  say("branching from " + record.branched_from + " at step " + std::to_string(ckpt.meta.step) + " (digest " +
      record.branched_digest + ") for " + std::to_string(steps) + " steps");
  Simulation sim = restore_simulation(std::move(ckpt), model, static_cast<int>(scenario.integer("run.threads")),
                                      options.checkpoint);
  return drive_run(sim, scenario, dir, record, DriverOptions{options.quiet, true, 0, true}, say);
}

}  // namespace dragsim
