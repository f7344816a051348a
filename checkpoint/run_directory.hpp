// The layout of a run directory and the small files that tie a run together:
//   scenario.toml  resolved scenario      run.json   target step, initial state, provenance
//   checkpoints/   step_<12 digits>.h5    events/    events.dse (one stream)
//   tracer.csv     samples                summary.json, log.txt
#pragma once
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace dragsim {

struct RunRecord {
  long target_step = 0;          // the run ends at this absolute step
  std::string initial_file;      // --initial, absolute path; empty for a packing
  std::string branched_from;     // checkpoint path of a branch; empty otherwise
  long branched_at_step = -1;
  std::string branched_digest;
  nlohmann::json initial_state = nlohmann::json::object();  // how the start state was made
  std::string source_version;    // the sources of the build that made the run (source_version.hpp)
};

class RunDirectory {
 public:
  explicit RunDirectory(std::filesystem::path root) : root_(std::move(root)) {}
  const std::filesystem::path& root() const { return root_; }
  std::filesystem::path scenario() const { return root_ / "scenario.toml"; }
  std::filesystem::path record() const { return root_ / "run.json"; }
  std::filesystem::path checkpoints() const { return root_ / "checkpoints"; }
  std::filesystem::path checkpoint(long step) const;
  std::filesystem::path events() const { return root_ / "events" / "events.dse"; }
  std::filesystem::path tracer_csv() const { return root_ / "tracer.csv"; }
  std::filesystem::path summary() const { return root_ / "summary.json"; }
  std::filesystem::path log() const { return root_ / "log.txt"; }

  // Checkpoint files by ascending step (from their names; contents are not checked here).
  std::vector<std::pair<long, std::filesystem::path>> list_checkpoints() const;

  void write_record(const RunRecord& record) const;
  RunRecord read_record() const;  // throws InputError naming the problem

 private:
  std::filesystem::path root_;
};

}  // namespace dragsim
