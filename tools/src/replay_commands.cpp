// Replay rests on determinism: restoring a checkpoint and stepping reproduces the original
// run bit for bit, so no dense trajectory is ever stored.
#include "tools/src/replay_commands.hpp"

#include <cstdio>
#include <filesystem>
#include <map>

#include "checkpoint/checkpoint.hpp"
#include "engine/simulation.hpp"
#include "replay/event_stream.hpp"
#include "tools/src/initial_state.hpp"
#include "tools/src/run_command.hpp"
#include "tools/src/run_directory.hpp"
#include "tools/src/run_driver.hpp"
#include "tools/src/scenario.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

Simulation restore_checkpoint(const Checkpoint& ckpt, const std::string& origin, int threads) {
  Scenario scenario;
  scenario.apply_text(ckpt.meta.scenario_toml, origin + " (stored scenario)");
  return Simulation::restore(scenario.model(), ckpt.state, ckpt.meta.has_tracer, threads);
}

// Digest events of a run's stream by step (empty when the run wrote none).
std::map<long, std::uint64_t> stream_digests(const RunDirectory& dir, std::string& note) {
  std::map<long, std::uint64_t> digests;
  if (!fs::exists(dir.events())) return digests;
  const StreamContents s = scan_event_stream(dir.events().string(), [&](Event&& e) {
    if (auto d = std::get_if<DigestEvent>(&e)) digests[d->step] = d->digest;
  });
  if (s.tail != StreamTail::clean) note = "event stream tail: " + s.problem;
  return digests;
}

}  // namespace

Checkpoint read_checkpoint_or_input_error(const std::string& path) {
  try {
    return read_checkpoint(path);
  } catch (const CheckpointError& e) {
    throw InputError(e.what());
  }
}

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
  const Checkpoint ckpt = read_checkpoint_or_input_error(chosen.string());
  if (ckpt.meta.fingerprint != build_fingerprint())
    std::fprintf(stderr, "warning: %s was written by another build (%s); this build (%s) may not replay it bitwise\n",
                 chosen.c_str(), ckpt.meta.fingerprint.c_str(), build_fingerprint().c_str());
  ReplayedState r{restore_checkpoint(ckpt, chosen.string(), threads), ckpt.meta, chosen.string()};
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
  meta.provenance = "{\"replayed_from\": \"" + fs::absolute(r.from_path).string() + "\"}";
  try {
    write_checkpoint(out, r.sim.snapshot(), meta);
  } catch (const CheckpointError& e) {
    throw RunFailure(e.what());
  }
  std::printf("replayed %s from step %ld to %ld: digest %s, written to %s\n", dir_path.c_str(), r.from_meta.step,
              r.sim.step_count(), hex_digest(r.sim.state_digest()).c_str(), out.c_str());
  return 0;
}

int audit_command(const std::string& dir_path, int threads) {
  const RunDirectory dir(dir_path);
  if (!fs::is_directory(dir.root())) throw InputError("run directory " + dir_path + " does not exist");
  const auto all = dir.list_checkpoints();
  if (all.empty()) throw InputError("no checkpoints in " + dir.checkpoints().string() + ": nothing to audit");
  std::string note;
  const std::map<long, std::uint64_t> digests = stream_digests(dir, note);
  if (!note.empty()) std::printf("note: %s\n", note.c_str());
  // Every file must be whole and from this build before any interval is re-run.
  const std::string here = build_fingerprint();
  for (const auto& [step, path] : all) {
    CheckpointMeta meta;
    try {
      meta = read_checkpoint_meta(path.string());
    } catch (const CheckpointError& e) {
      std::printf("audit: FAILED: checkpoint %s is damaged: %s\n", path.c_str(), e.what());
      return 2;
    }
    if (meta.fingerprint != here) {
      std::printf("audit: CANNOT REPLAY: %s was written by a build that cannot replay it bitwise here\n"
                  "  file:  %s\n  this:  %s\n", path.c_str(), meta.fingerprint.c_str(), here.c_str());
      return 2;
    }
    auto logged = digests.find(meta.step);
    if (logged != digests.end() && logged->second != meta.state_digest) {
      std::printf("audit: DIVERGED at step %ld: checkpoint %s has digest %s, the live run logged %s\n", meta.step,
                  path.c_str(), hex_digest(meta.state_digest).c_str(), hex_digest(logged->second).c_str());
      return 1;
    }
  }
  long checked_digests = 0;
  for (std::size_t k = 0; k < all.size(); ++k) {
    const Checkpoint ckpt = read_checkpoint_or_input_error(all[k].second);
    Simulation sim = restore_checkpoint(ckpt, all[k].second.string(), threads);
    if (sim.state_digest() != ckpt.meta.state_digest) {
      std::printf("audit: DIVERGED at step %ld: checkpoint %s restores to digest %s, not its recorded %s\n",
                  ckpt.meta.step, all[k].second.c_str(), hex_digest(sim.state_digest()).c_str(),
                  hex_digest(ckpt.meta.state_digest).c_str());
      return 1;
    }
    if (k + 1 == all.size()) break;
    const long end = all[k + 1].first;
    // Step through the interval, checking every digest the live run logged on the way.
    for (auto it = digests.upper_bound(sim.step_count()); it != digests.end() && it->first <= end; ++it) {
      sim.run(it->first - sim.step_count());
      ++checked_digests;
      if (sim.state_digest() != it->second) {
        std::printf("audit: DIVERGED at step %ld in interval [%ld, %ld]: digest %s, the live run logged %s\n",
                    it->first, all[k].first, end, hex_digest(sim.state_digest()).c_str(),
                    hex_digest(it->second).c_str());
        return 1;
      }
    }
    sim.run(end - sim.step_count());
    const CheckpointMeta next = read_checkpoint_meta(all[k + 1].second.string());
    if (sim.state_digest() != next.state_digest) {
      std::printf("audit: DIVERGED in interval [%ld, %ld]: re-run digest %s at step %ld, checkpoint has %s\n",
                  all[k].first, end, hex_digest(sim.state_digest()).c_str(), end, hex_digest(next.state_digest).c_str());
      return 1;
    }
    std::printf("audit: interval [%ld, %ld] ok\n", all[k].first, end);
  }
  std::printf("audit: OK: %zu checkpoints, %zu intervals and %ld stream digests reproduce bitwise\n", all.size(),
              all.size() - 1, checked_digests);
  return 0;
}

int inspect_command(const std::string& path) {
  if (!fs::exists(path)) throw InputError(path + " does not exist");
  if (is_checkpoint_file(path)) {
    const Checkpoint ckpt = read_checkpoint_or_input_error(path);
    std::printf("dragsim checkpoint %s\n  step:        %ld\n  digest:      %s\n  bodies:      %zu\n"
                "  springs:     %zu\n  tracer:      %s\n  fingerprint: %s\n  this build:  %s%s\n"
                "  events at:   byte %llu\n  provenance:  %s\n",
                path.c_str(), ckpt.meta.step, hex_digest(ckpt.meta.state_digest).c_str(), ckpt.state.bodies.size(),
                ckpt.state.springs.size(), ckpt.meta.has_tracer ? "yes" : "no", ckpt.meta.fingerprint.c_str(),
                build_fingerprint().c_str(),
                ckpt.meta.fingerprint == build_fingerprint() ? " (same: replays bitwise)" : " (DIFFERENT build)",
                static_cast<unsigned long long>(ckpt.meta.events_offset), ckpt.meta.provenance.c_str());
    return 0;
  }
  if (is_event_stream_file(path)) {
    long first = -1, last = -1, begins = 0, ends = 0, samples = 0, digests = 0, chains = 0, count = 0;
    std::uint64_t last_digest = 0;
    long last_digest_step = -1;
    const StreamContents s = scan_event_stream(path, [&](Event&& e) {
      ++count;
      const long step = std::visit([](const auto& ev) { return static_cast<long>(ev.step); }, e);
      if (first < 0) first = step;
      last = step;
      if (std::holds_alternative<ContactBegin>(e)) ++begins;
      if (std::holds_alternative<ContactEnd>(e)) ++ends;
      if (std::holds_alternative<TracerSampleEvent>(e)) ++samples;
      if (std::holds_alternative<ForceChainFrame>(e)) ++chains;
      if (auto d = std::get_if<DigestEvent>(&e)) {
        ++digests;
        last_digest = d->digest;
        last_digest_step = d->step;
      }
    });
    std::printf("dragsim event stream %s\n  fingerprint: %s\n  steps:       %ld .. %ld\n  frames:      %zu, %llu of "
                "%llu bytes valid\n  events:      %zu (contact begin %ld, end %ld, tracer samples %ld, digests %ld, "
                "force chains %ld)\n  last digest: %s at step %ld\n  tail:        %s\n",
                path.c_str(), s.fingerprint.c_str(), first, last, s.frame_ends.size(),
                static_cast<unsigned long long>(s.valid_bytes), static_cast<unsigned long long>(s.file_bytes),
                static_cast<std::size_t>(count), begins, ends, samples, digests, chains, hex_digest(last_digest).c_str(),
                last_digest_step,
                s.tail == StreamTail::clean ? "clean" : (s.tail == StreamTail::truncated ? "TRUNCATED: " : "CORRUPT: "));
    if (s.tail != StreamTail::clean) std::printf("               %s\n", s.problem.c_str());
    return s.tail == StreamTail::clean ? 0 : 1;
  }
  throw InputError(path + " is neither a dragsim checkpoint nor a dragsim event stream (unknown magic bytes)");
}

}  // namespace dragsim
