// `dragsim run`: resolve a scenario, build the scene, step it with a progress line, and
// write scenario.toml, tracer.csv, summary.json and log.txt into a fresh output directory.
#pragma once
#include <stdexcept>
#include <string>
#include <vector>

namespace dragsim {

struct RunOptions {
  std::string scenario_path;
  std::string out_dir;
  long steps = -1;    // overrides run.steps when >= 0
  int threads = -1;   // overrides run.threads when >= 1
  std::vector<std::string> overrides;  // section.key=value
  std::string initial_file;
  bool force = false;  // allow an existing output directory
  bool quiet = false;  // no progress line
};

// A failure while running (exit code 1), as opposed to bad input (exit code 2).
struct RunFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Returns the exit code. Bad input throws ScenarioError, InputError or PackingError.
int run_command(const RunOptions& options);

}  // namespace dragsim
