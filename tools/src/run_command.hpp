// The run-directory commands: `run` (a new run), `resume` (continue from the last good
// checkpoint) and `branch` (a new run from any checkpoint with changed parameters).
#pragma once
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

struct ResumeOptions {
  std::string dir;
  long steps = -1;    // new absolute target; default: the run's own
  int threads = -1;
  bool quiet = false;
};

struct BranchOptions {
  std::string checkpoint;
  std::string out_dir;
  long steps = -1;    // steps to run after the branch point; default run.steps
  int threads = -1;
  std::vector<std::string> overrides;
  bool force = false;
  bool quiet = false;
};

// Each returns the exit code. Bad input throws ScenarioError, InputError or PackingError.
int run_command(const RunOptions& options);
int resume_command(const ResumeOptions& options);
int branch_command(const BranchOptions& options);

}  // namespace dragsim
