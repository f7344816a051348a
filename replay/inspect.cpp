// What a file is and holds, told by its magic bytes: a checkpoint or an event stream.
#include "replay/inspect.hpp"

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/restore.hpp"
#include "checkpoint/source_version.hpp"
#include "replay/event_stream.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

// Whether this build replays a file of that fingerprint bitwise.
const char* replay_verdict(const std::string& fingerprint) {
  if (fingerprint == build_fingerprint()) return " (same build: replays bitwise)";
  if (arithmetic_contract(fingerprint) == arithmetic_contract(build_fingerprint()))
    return " (another compiler, the same arithmetic contract: replays bitwise, the digests decide)";
  if (predates_xxh64_digest(fingerprint) &&
      arithmetic_contract(fingerprint + "; state-digest xxh64") == arithmetic_contract(build_fingerprint()))
    return " (the earlier state-digest function: its states replay bitwise, its digests cannot be checked here)";
  return " (DIFFERENT arithmetic contract: cannot replay bitwise)";
}

}  // namespace

int inspect_command(const std::string& path) {
  if (!fs::exists(path)) throw InputError(path + " does not exist");
  if (is_checkpoint_file(path)) {
    const Checkpoint ckpt = read_checkpoint_or_input_error(path);
    std::string source = "(not recorded)";
    try {
      const auto p = nlohmann::json::parse(ckpt.meta.provenance);
      if (p.contains("source_version")) source = p["source_version"].get<std::string>();
    } catch (const std::exception&) {
      source = "(provenance unreadable)";
    }
    std::printf("dragsim checkpoint %s\n  step:        %ld\n  digest:      %s\n  bodies:      %zu\n"
                "  springs:     %zu\n  tracer:      %s\n  source:      %s\n  this source: %s\n"
                "  fingerprint: %s\n  this build:  %s%s\n  events at:   byte %llu\n  provenance:  %s\n",
                path.c_str(), ckpt.meta.step, hex_digest(ckpt.meta.state_digest).c_str(), ckpt.state.bodies.size(),
                ckpt.state.springs.size(), ckpt.meta.has_tracer ? "yes" : "no", source.c_str(), source_version(),
                ckpt.meta.fingerprint.c_str(), build_fingerprint().c_str(), replay_verdict(ckpt.meta.fingerprint),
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
    std::printf("dragsim event stream %s\n  fingerprint: %s%s\n  steps:       %ld .. %ld\n  frames:      %zu, %llu of "
                "%llu bytes valid\n  events:      %zu (contact begin %ld, end %ld, tracer samples %ld, digests %ld, "
                "force chains %ld)\n  last digest: %s at step %ld\n  provenance:  %s\n  this source: %s\n  tail:        %s\n",
                path.c_str(), s.fingerprint.c_str(), replay_verdict(s.fingerprint), first, last, s.frame_ends.size(),
                static_cast<unsigned long long>(s.valid_bytes), static_cast<unsigned long long>(s.file_bytes),
                static_cast<std::size_t>(count), begins, ends, samples, digests, chains, hex_digest(last_digest).c_str(),
                last_digest_step, s.provenance.empty() ? "(not recorded)" : s.provenance.c_str(), source_version(),
                s.tail == StreamTail::clean ? "clean" : (s.tail == StreamTail::truncated ? "TRUNCATED: " : "CORRUPT: "));
    if (s.tail != StreamTail::clean) std::printf("               %s\n", s.problem.c_str());
    return s.tail == StreamTail::clean ? 0 : 1;
  }
  throw InputError(path + " is neither a dragsim checkpoint nor a dragsim event stream (unknown magic bytes)");
}

}  // namespace dragsim
