#include "replay/progress_line.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

namespace dragsim {

ProgressLine::ProgressLine(std::string label, long total)
    : label_(std::move(label)), total_(std::max(total, 1L)), tty_(isatty(STDERR_FILENO)), started_(Clock::now()),
      last_(started_) {}

void ProgressLine::update(long done, const std::string& detail) {
  const auto now = Clock::now();
  const long tenth = 10 * done / total_;
  const bool due = tty_ ? std::chrono::duration<double>(now - last_).count() >= 0.5 || done == total_
                        : tenth > last_tenth_;
  if (!due) return;
  last_ = now;
  last_tenth_ = tenth;
  const double elapsed = std::chrono::duration<double>(now - started_).count();
  const double rate = done / std::max(elapsed, 1e-9);
  std::fprintf(stderr, "%s%s: %ld/%ld (%3.0f%%)%s%s  %.1f/s  ETA %.0f s%s", tty_ ? "\r" : "", label_.c_str(), done,
               total_, 100.0 * done / total_, detail.empty() ? "" : ", ", detail.c_str(), rate,
               (total_ - done) / std::max(rate, 1e-9), tty_ ? "   " : "\n");
  open_ = tty_;
}

void ProgressLine::finish() {
  if (open_) std::fprintf(stderr, "\n");
  open_ = false;
}

}  // namespace dragsim
