// Order statistics of a benchmark's rounds: the nearest-rank quantile, for the medians and
// quartiles that team_efficiency.cpp and size_ratio.cpp print.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

// q in [0, 1]; v must not be empty.
inline double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}
// The upper of the two middle values for an even count.
inline double median(const std::vector<double>& v) { return quantile(v, 0.5); }
