#include "replay/statistics.hpp"

#include <cmath>

namespace dragsim {

std::size_t mser5_truncation(const std::vector<double>& series) {
  constexpr std::size_t batch = 5;
  const std::size_t nb = series.size() / batch;
  if (nb < 4) return 0;
  std::vector<double> means(nb);
  for (std::size_t b = 0; b < nb; ++b) {
    double s = 0.0;
    for (std::size_t k = 0; k < batch; ++k) s += series[b * batch + k];
    means[b] = s / batch;
  }
  // Each truncation's sum of squares by Welford's update, adding batches from the end: O(1)
  // each, without the cancellation of sum x^2 - m mean^2, which on a constant series (a
  // velocity-driven tracer) left round-off to pick the cut.
  std::vector<double> score(nb / 2 + 1);
  double mean = 0.0, ss = 0.0;
  for (std::size_t d = nb; d-- > 0;) {
    const double m = static_cast<double>(nb - d);
    const double delta = means[d] - mean;
    mean += delta / m;
    ss += delta * (means[d] - mean);
    if (d <= nb / 2) score[d] = ss / (m * m);
  }
  std::size_t best = 0;  // the first minimum
  for (std::size_t d = 1; d <= nb / 2; ++d)
    if (score[d] < score[best]) best = d;
  return best * batch;
}

BlockMean block_average(const std::vector<double>& series, std::size_t begin, std::size_t end,
                        int blocks) {
  BlockMean r;
  const std::size_t n = end > begin ? end - begin : 0;
  double total = 0.0;
  for (std::size_t k = begin; k < end; ++k) total += series[k];
  r.mean = n ? total / n : NAN;
  const std::size_t per_block = n / blocks;
  if (per_block < 2) {
    r.stderr_ = NAN;
    return r;
  }
  r.blocks = blocks;
  std::vector<double> block_means(blocks);
  double grand = 0.0;
  for (int b = 0; b < blocks; ++b) {
    double s = 0.0;
    for (std::size_t k = 0; k < per_block; ++k) s += series[begin + b * per_block + k];
    block_means[b] = s / per_block;
    grand += block_means[b];
  }
  grand /= blocks;
  double var = 0.0;
  for (double m : block_means) var += (m - grand) * (m - grand);
  var /= (blocks - 1);
  r.stderr_ = std::sqrt(var / blocks);
  return r;
}

double sample_standard_deviation(const std::vector<double>& values) {
  if (values.size() < 2) return NAN;
  double mean = 0.0, sum_squares = 0.0;
  for (double x : values) mean += x;
  mean /= values.size();
  for (double x : values) sum_squares += (x - mean) * (x - mean);
  return std::sqrt(sum_squares / (values.size() - 1));
}

}  // namespace dragsim
