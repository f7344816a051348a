// The audit re-runs every checkpoint interval of a finished run and compares digests: with
// a deterministic engine, any difference is a divergence, and the first one is named.
#include "replay/audit.hpp"

#include <cstdio>
#include <filesystem>
#include <map>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/restore.hpp"
#include "checkpoint/run_directory.hpp"
#include "checkpoint/source_version.hpp"
#include "engine/simulation.hpp"
#include "replay/event_stream.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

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

// The fingerprint the run's first checkpoint records (damage is reported by the loop below).
std::string read_checkpoint_meta_or_note(const std::string& path) {
  try {
    return read_checkpoint_meta(path).fingerprint;
  } catch (const CheckpointError&) {
    return "(unreadable: " + path + ")";
  }
}

}  // namespace

int audit_command(const std::string& dir_path, int threads) {
  const RunDirectory dir(dir_path);
  if (!fs::is_directory(dir.root())) throw InputError("run directory " + dir_path + " does not exist");
  const auto all = dir.list_checkpoints();
  if (all.empty()) throw InputError("no checkpoints in " + dir.checkpoints().string() + ": nothing to audit");
  std::string note;
  const std::map<long, std::uint64_t> digests = stream_digests(dir, note);
  if (!note.empty()) std::printf("note: %s\n", note.c_str());
  // Every file must be whole, and from a build with this build's arithmetic contract,
  // before any interval is re-run; then the digests decide (another compiler is fine).
  const std::string here = build_fingerprint(), contract = arithmetic_contract(here);
  const RunRecord record = fs::exists(dir.record()) ? dir.read_record() : RunRecord{};
  std::printf("audit: run made by  %s\n       run's build   %s\n       this source   %s\n       this build    %s\n",
              record.source_version.empty() ? "(not recorded)" : record.source_version.c_str(),
              read_checkpoint_meta_or_note(all.front().second.string()).c_str(), source_version(), here.c_str());
  for (const auto& [step, path] : all) {
    CheckpointMeta meta;
    try {
      meta = read_checkpoint_meta(path.string());
    } catch (const CheckpointError& e) {
      std::printf("audit: FAILED: checkpoint %s is damaged: %s\n", path.c_str(), e.what());
      return 2;
    }
    if (arithmetic_contract(meta.fingerprint) != contract) {
      std::printf("audit: CANNOT REPLAY: %s was written under another arithmetic contract (format, byte order, "
                  "type sizes, flags or FPU mode), so this build cannot replay it bitwise\n"
                  "  file:  %s\n  this:  %s\n", path.c_str(), meta.fingerprint.c_str(), here.c_str());
      if (predates_xxh64_digest(meta.fingerprint))
        std::printf("  (the file predates the XXH64 state digest of 2026-12-15: its states replay bitwise, but its "
                    "digests can be checked only by a build from before)\n");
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
    Simulation sim = restore_simulation(ckpt, threads, all[k].second.string());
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

}  // namespace dragsim
