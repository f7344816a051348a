// Time-series statistics for steady-state means: where the transient ends (MSER-5) and
// the standard error of the mean by block averaging.
#pragma once
#include <cstddef>
#include <vector>

namespace dragsim {

// MSER-5 (White 1997): batch the series into means of 5, and choose the truncation d that
// minimises the squared standard error of the remaining batches, sum (x - mean)^2 / (n-d)^2,
// searched over the first half only (the first of equal minima). Returns the first steady
// sample index; 0 for fewer than 20 samples.
std::size_t mser5_truncation(const std::vector<double>& series);

// The sample standard deviation (n - 1 in the denominator) of independent values, such as
// bootstrap replicas; NaN for fewer than two.
double sample_standard_deviation(const std::vector<double>& values);

struct BlockMean {
  double mean = 0.0;
  double stderr_ = 0.0;  // NaN when there are too few samples for blocks
  int blocks = 0;
};

// Mean of series[begin, end) and its standard error from `blocks` equal blocks:
// sd(block means) / sqrt(blocks). Blocks much longer than the correlation time make the
// block means independent; 16 blocks keep the error of the error near 18%.
BlockMean block_average(const std::vector<double>& series, std::size_t begin, std::size_t end,
                        int blocks = 16);

}  // namespace dragsim
