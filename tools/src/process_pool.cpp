// The pool waits for any child (waitpid(-1)), so it must be the only one reaping children.
#include "tools/src/process_pool.hpp"

#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <map>

#include "replay/subprocess.hpp"

namespace dragsim {

ProcessPool::ProcessPool(int workers, std::string label) : workers_(std::max(1, workers)), label_(std::move(label)) {}

void ProcessPool::run(const std::vector<std::vector<std::string>>& jobs, const std::vector<std::string>& names) {
  std::map<pid_t, std::string> running;
  std::size_t next = 0;
  while (next < jobs.size() || !running.empty()) {
    while (next < jobs.size() && static_cast<int>(running.size()) < workers_) {
      const pid_t pid = spawn_program(jobs[next]);
      if (pid > 0)
        running[pid] = names[next];
      else
        failures_.push_back(names[next] + ": could not start");
      ++next;
    }
    int status = 0;
    const pid_t done = waitpid(-1, &status, 0);
    if (done < 0) break;
    auto it = running.find(done);
    if (it == running.end()) continue;
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    std::fprintf(stderr, "%s: %s %s\n", label_.c_str(), it->second.c_str(), code == 0 ? "done" : "FAILED (see its log.txt)");
    if (code != 0) failures_.push_back(it->second + ": exit " + std::to_string(code));
    running.erase(it);
  }
}

}  // namespace dragsim
