#include "replay/subprocess.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "replay/installation.hpp"

extern char** environ;  // the process environment, handed on to spawned programs

namespace dragsim {
namespace fs = std::filesystem;

pid_t spawn_program(const std::vector<std::string>& argv) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  pid_t pid = 0;
  const int started = posix_spawn(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  return started == 0 ? pid : -1;
}

int run_program(const std::vector<std::string>& argv) {
  const pid_t pid = spawn_program(argv);
  if (pid < 0) return -1;
  int status = 0;
  if (waitpid(pid, &status, 0) < 0) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

void draw_plot(const std::string& script, const std::vector<std::string>& args) {
  const fs::path path = installation().data / "tools" / script;
  // h5py in the script reads our files with our zstd filter; unless the user chose a plugin
  // path, only ours is searched (PITFALLS.md: other plugins in the path can break the read).
  if (!std::getenv("HDF5_PLUGIN_PATH")) setenv("HDF5_PLUGIN_PATH", installation().hdf5_plugins.c_str(), 1);
  if (!fs::exists("/usr/bin/python3") || !fs::exists(path)) {
    std::fprintf(stderr, "note: no PNG (/usr/bin/python3 or %s missing)\n", path.c_str());
    return;
  }
  std::vector<std::string> argv = {"/usr/bin/python3", path.string()};
  argv.insert(argv.end(), args.begin(), args.end());
  if (run_program(argv) != 0) std::fprintf(stderr, "note: no PNG (%s failed: matplotlib or h5py missing?)\n", script.c_str());
}

}  // namespace dragsim
