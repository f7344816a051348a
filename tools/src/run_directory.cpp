#include "tools/src/run_directory.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "tools/src/initial_state.hpp"
#include "tools/src/run_command.hpp"

extern char** environ;  // the process environment, handed on to spawned programs

namespace dragsim {
namespace fs = std::filesystem;

fs::path RunDirectory::checkpoint(long step) const {
  char name[64];
  std::snprintf(name, sizeof name, "step_%012ld.h5", step);
  return checkpoints() / name;
}

std::vector<std::pair<long, fs::path>> RunDirectory::list_checkpoints() const {
  std::vector<std::pair<long, fs::path>> found;
  std::error_code ec;
  if (!fs::is_directory(checkpoints(), ec)) return found;
  for (const auto& entry : fs::directory_iterator(checkpoints(), ec)) {
    const std::string name = entry.path().filename().string();
    long step = -1;
    char tail[8] = {0};
    if (name.size() == 20 && std::sscanf(name.c_str(), "step_%12ld.%2s", &step, tail) == 2 &&
        std::string(tail) == "h5")
      found.emplace_back(step, entry.path());
  }
  std::sort(found.begin(), found.end());
  return found;
}

void write_file_atomically(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) throw RunFailure("cannot write " + tmp.string() + ": " + std::strerror(errno));
  const char* p = text.data();
  std::size_t left = text.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0) {
      const int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      throw RunFailure("cannot write " + path.string() + ": " + std::strerror(err));
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw RunFailure("cannot write " + path.string() + ": " + std::strerror(err));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw RunFailure("cannot rename " + tmp.string() + ": " + std::strerror(err));
  }
  // The rename itself is durable only once the directory is synced.
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  const int dir_fd = ::open(parent.c_str(), O_RDONLY | O_DIRECTORY);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
}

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

void RunDirectory::write_record(const RunRecord& r) const {
  nlohmann::ordered_json j;
  j["target_step"] = r.target_step;
  j["initial_file"] = r.initial_file;
  j["branched_from"] = r.branched_from;
  j["branched_at_step"] = r.branched_at_step;
  j["branched_digest"] = r.branched_digest;
  j["initial_state"] = r.initial_state;
  write_file_atomically(record(), j.dump(2) + "\n");
}

RunRecord RunDirectory::read_record() const {
  std::ifstream in(record());
  if (!in) throw InputError(root_.string() + " is not a dragsim run directory (no run.json)");
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    RunRecord r;
    r.target_step = j.at("target_step").get<long>();
    r.initial_file = j.at("initial_file").get<std::string>();
    r.branched_from = j.at("branched_from").get<std::string>();
    r.branched_at_step = j.at("branched_at_step").get<long>();
    r.branched_digest = j.at("branched_digest").get<std::string>();
    r.initial_state = j.value("initial_state", nlohmann::json::object());
    return r;
  } catch (const std::exception& e) {
    throw InputError(record().string() + " is damaged: " + e.what());
  }
}

}  // namespace dragsim
