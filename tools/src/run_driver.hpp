// Steps a simulation to its target while writing a run directory: tracer samples, the
// event stream, periodic crash-safe checkpoints, a progress line, and at the end the
// summary. Output never feeds back into the trajectory (promise P2).
#pragma once
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>

#include "engine/simulation.hpp"
#include "checkpoint/run_directory.hpp"
#include "checkpoint/scenario.hpp"

namespace dragsim {

struct DriverOptions {
  bool quiet = false;
  bool fresh = true;                 // a new run: write the start checkpoint and step events
  std::uint64_t events_offset = 0;   // resume: cut the event stream back to this
  bool restored_start = false;       // a branch: the start state was restored, not stepped
};

// Where a run's files come from, for checkpoints, the event stream's header and the summary:
// the source versions (of this build and of the run's maker), the resolved scenario's
// XXH64 (text_digest) and the branch parent.
nlohmann::ordered_json run_provenance(const RunRecord& record, const std::string& scenario_toml);

// Messages go to log.txt and stderr (--quiet only silences the progress line).
class Logger {
 public:
  explicit Logger(const std::filesystem::path& path);
  void operator()(const std::string& line);

 private:
  std::filesystem::path path_;
};

// Returns the exit code: 0 when the target was reached, 1 when interrupted by a signal
// (after writing a checkpoint). Throws RunFailure on a blow-up or an I/O failure.
int drive_run(Simulation& sim, const Scenario& scenario, const RunDirectory& dir, const RunRecord& record,
              const DriverOptions& options, Logger& say);

}  // namespace dragsim
