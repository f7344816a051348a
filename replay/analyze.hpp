// `dragsim analyze`: one replay pass over a window feeds every analysis asked for (fields,
// surface flow, force chains). Its files equal, byte for byte, those of `dragsim fields`,
// `surface` and `chains` on the same window, which are passes with one observer each.
#pragma once
#include <string>
#include <vector>

#include "replay/fields.hpp"
#include "replay/surface.hpp"

namespace dragsim {

struct AnalyzeOptions {
  long from = 0, to = 0, every = 100;
  bool fields = false, surface = false;
  long chains_every = 0;  // > 0: force chains at from, from + M, ... (every run)
  double bin = 2.0, half_width = 25.0;  // fields
  int bins = 36;                        // surface
  std::string surface_out;
  int threads = 1;
};

int analyze_command(const std::vector<std::string>& dirs, const AnalyzeOptions& options);

}  // namespace dragsim
