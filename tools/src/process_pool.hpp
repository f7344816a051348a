// A bounded pool of child processes (a sweep's runs, the yield probes): jobs are command lines
// (argv) started in order, at most `workers` at once, each reported on stderr when it ends.
#pragma once
#include <string>
#include <vector>

namespace dragsim {

class ProcessPool {
 public:
  // `label` starts each line it prints ("sweep: NAME done").
  ProcessPool(int workers, std::string label);
  // Runs every job and waits for all; a job that cannot start or exits non-zero is a failure.
  void run(const std::vector<std::vector<std::string>>& jobs, const std::vector<std::string>& names);
  const std::vector<std::string>& failures() const { return failures_; }

 private:
  int workers_;
  std::string label_;
  std::vector<std::string> failures_;
};

}  // namespace dragsim
