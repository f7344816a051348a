#include "tools/src/tracer_log.hpp"

#include <unistd.h>

#include <cerrno>
#include <cinttypes>
#include <cstring>
#include <fstream>
#include <sstream>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/run_directory.hpp"
#include "tools/src/run_command.hpp"

namespace dragsim {

namespace {
bool parse_row(const std::string& line, TracerRow& r) {
  double* fields[] = {&r.time, &r.x, &r.y, &r.vx, &r.vy, &r.fx_contact, &r.fy_contact,
                      &r.omega, &r.grains_vx, &r.wall_fx, &r.plate_fx};
  const char* p = line.c_str();
  char* end = nullptr;
  errno = 0;
  r.step = std::strtol(p, &end, 10);
  if (end == p || *end != ',') return false;
  for (double* f : fields) {
    p = end + 1;
    *f = std::strtod(p, &end);
    if (end == p) return false;
    if (f != fields[10] && *end != ',') return false;
  }
  return *end == '\0';
}
}  // namespace

std::vector<TracerRow> read_tracer_log(const std::filesystem::path& path) {
  std::vector<TracerRow> rows;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    TracerRow r{};
    if (parse_row(line, r)) rows.push_back(r);
  }
  return rows;
}

TracerLog::TracerLog(const std::filesystem::path& path, long keep_through_step) : path_(path) {
  if (std::filesystem::exists(path)) {
    std::ostringstream kept;
    kept << kTracerHeader << "\n";
    std::ifstream in(path);
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      TracerRow r{};
      // A line is kept only when whole (newline-terminated) and within the checkpoint.
      if (!in.eof() && parse_row(line, r) && r.step <= keep_through_step) kept << line << "\n";
    }
    write_file_atomically(path, kept.str());
  } else {
    write_file_atomically(path, std::string(kTracerHeader) + "\n");
  }
  file_ = std::fopen(path.c_str(), "a");
  if (!file_) throw RunFailure("cannot open " + path.string() + ": " + std::strerror(errno));
}

TracerLog::~TracerLog() {
  if (file_) std::fclose(file_);
}

void TracerLog::append(const TracerRow& r) {
  std::fprintf(file_, "%ld,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", r.step, r.time, r.x,
               r.y, r.vx, r.vy, r.fx_contact, r.fy_contact, r.omega, r.grains_vx, r.wall_fx, r.plate_fx);
}

void TracerLog::sync() {
  if (std::fflush(file_) != 0 || ::fsync(fileno(file_)) != 0)
    throw RunFailure("cannot write " + path_.string() + ": " + std::strerror(errno));
}

}  // namespace dragsim
