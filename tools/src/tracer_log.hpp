// tracer.csv: one row per sample. Rows are written with 17 significant digits, so reading
// them back gives the same doubles, and a resumed run's file equals the unbroken one's.
#pragma once
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace dragsim {

struct TracerRow {
  long step;
  double time, x, y, vx, vy, fx_contact, fy_contact, omega;
  double grains_vx;        // grains' centre-of-mass velocity along x
  double wall_fx, plate_fx;  // x-forces of the walls and the plate on the whole bed
};

inline constexpr const char* kTracerHeader =
    "step,time,x,y,vx,vy,fx_contact,fy_contact,omega,grains_vx,wall_fx,plate_fx";

class TracerLog {
 public:
  // Opens for appending; a new file gets the header. Rows beyond `keep_through_step` (from
  // a run that went on after its last checkpoint, or a torn last line) are cut first.
  TracerLog(const std::filesystem::path& path, long keep_through_step);
  ~TracerLog();
  void append(const TracerRow& row);
  void sync();  // flush and fsync: called before each checkpoint

 private:
  std::filesystem::path path_;
  std::FILE* file_ = nullptr;
};

// Reads every complete, well-formed row (a torn last line is ignored).
std::vector<TracerRow> read_tracer_log(const std::filesystem::path& path);

}  // namespace dragsim
