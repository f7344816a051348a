// A progress line on stderr for the replay commands (events, export, movie), in the run's
// style: rewritten in place every half second on a terminal, otherwise one line at each tenth.
#pragma once
#include <chrono>
#include <string>

namespace dragsim {

class ProgressLine {
 public:
  // `label` starts the line ("movie"); `total` items (frames, steps) are expected.
  ProgressLine(std::string label, long total);
  // `done` items so far; `detail` follows the count ("step 1200").
  void update(long done, const std::string& detail = "");
  void finish();  // ends the line on a terminal

 private:
  using Clock = std::chrono::steady_clock;
  std::string label_;
  long total_;
  bool tty_;
  Clock::time_point started_, last_;
  long last_tenth_ = 0;
  bool open_ = false;
};

}  // namespace dragsim
