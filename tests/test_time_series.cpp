// The steady-window statistics against known answers: MSER-5 truncation and block errors on
// synthetic series with a known transient, mean and correlation; the motion class and the
// momentum-balance flag of summary.json on made-up tracer series.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "engine/rng.hpp"
#include "replay/statistics.hpp"
#include "tools/src/summary.hpp"

using namespace dragsim;

namespace {
// Uniform noise of mean 0 and standard deviation 1 (half-width sqrt 3): the project's portable
// Rng, and no transcendental functions, so the same bits everywhere. Block and batch means of
// many samples are near Gaussian, which the chi-square bounds below assume.
double noise(Rng& rng) { return std::sqrt(3.0) * (2.0 * rng.uniform() - 1.0); }

std::vector<double> white_noise(Rng& rng, std::size_t n, double mean = 0.0) {
  std::vector<double> x(n);
  for (double& v : x) v = mean + noise(rng);
  return x;
}

// x_{k+1} = a x_k + e_k with unit-variance e: sigma_x^2 = 1 / (1 - a^2). Started after a
// burn-in of 200 steps (a^200 < 1e-9 at a = 0.9), so the series is stationary.
std::vector<double> ar1(Rng& rng, std::size_t n, double a) {
  double x = 0.0;
  for (int k = 0; k < 200; ++k) x = a * x + noise(rng);
  std::vector<double> s(n);
  for (double& v : s) v = x = a * x + noise(rng);
  return s;
}
}  // namespace

// A transient of amplitude 20 sigma decaying with tau = 125 samples over the first 20% of
// 5000 samples (20 e^{-1000/125} = 0.007 sigma at 20%), then unit white noise about 3.
// Removing a batch of bias b lowers the MSER score when b^2 > ~2 sigma_b^2 (sigma_b = 1/sqrt 5,
// the batch-mean noise), so the cut lands where b ~ 0.6 sigma, near sample 430.
TEST(TimeSeries, Mser5CutsAfterAKnownTransient) {
  Rng rng(11);
  std::vector<double> x = white_noise(rng, 5000, 3.0);
  for (std::size_t k = 0; k < x.size(); ++k) x[k] += 20.0 * std::exp(-static_cast<double>(k) / 125.0);
  const std::size_t d = mser5_truncation(x);
  // After the transient: up to sample 250 its bias is over 6 sigma_b (20 e^{-2} = 2.7), which
  // only a 4.6 sigma_b noise excursion in a batch could leave in the window.
  EXPECT_GE(d, 250u);
  // Not far into the steady part: past sample 770 the bias is under 0.1 sigma_b and the series
  // is noise, which MSER cuts by more than 40 batches (200 samples) only with chi2_40 > 80,
  // P < 2e-4 (see the next test); 770 + 200 stays under the 20% mark.
  EXPECT_LE(d, 1000u);
}

// On stationary noise the cut is small: cutting d batches lowers the score only if their
// squared deviations exceed ~2 d sigma_b^2, chi2_d > 2d, whose chance at d = 40 batches
// (200 samples, 4% of 5000) is 1.8e-4. (A Monte Carlo of 2000 series put the largest cut at 110.)
TEST(TimeSeries, Mser5CutsLittleFromStationaryNoise) {
  for (std::uint64_t seed : {21, 22, 23}) {
    Rng rng(seed);
    EXPECT_LE(mser5_truncation(white_noise(rng, 5000, 3.0)), 200u) << "seed " << seed;
  }
}

// A constant series has nothing to cut (every truncation scores zero, the first one wins),
// whatever its value's rounding.
TEST(TimeSeries, Mser5KeepsAllOfAConstantSeries) {
  for (double c : {0.0, 1.0, 0.1, 1.0 / 3.0, -2.7e-5, 12345.678})
    EXPECT_EQ(mser5_truncation(std::vector<double>(1000, c)), 0u) << "constant " << c;
}

// Under 20 samples (four batches of five) there is nothing to compare: 0, even with an obvious
// transient; at 20 the same transient (one batch at 100, the rest exact zeros) is cut.
TEST(TimeSeries, Mser5LeavesShortSeriesWhole) {
  for (std::size_t n : {0, 1, 5, 19}) {
    std::vector<double> x(n, 0.0);
    for (std::size_t k = 0; k < std::min<std::size_t>(n, 5); ++k) x[k] = 100.0;
    EXPECT_EQ(mser5_truncation(x), 0u) << n << " samples";
  }
  std::vector<double> x(20, 0.0);
  for (std::size_t k = 0; k < 5; ++k) x[k] = 100.0;
  EXPECT_EQ(mser5_truncation(x), 5u);
}

// White noise of sigma = 1: the block error estimates sigma / sqrt(n). Its square is 1/15 of a
// chi-square with 15 degrees of freedom (16 independent block means), so one estimate's relative
// error is 1/sqrt(30) = 18%; over 64 independent series the mean of the squares has a relative
// sd of sqrt(2/15)/8 = 4.6%.
TEST(TimeSeries, BlockErrorOfWhiteNoiseIsSigmaOverRootN) {
  constexpr std::size_t n = 16000;
  const double expected = 1.0 / std::sqrt(static_cast<double>(n));
  double sum_squares = 0.0;
  for (int r = 0; r < 64; ++r) {
    Rng rng(100 + r);
    const BlockMean b = block_average(white_noise(rng, n), 0, n);
    ASSERT_EQ(b.blocks, 16);
    // One series: within 3 errors of the error (3 x 18%).
    EXPECT_NEAR(b.stderr_ / expected, 1.0, 3.0 * 0.183) << "series " << r;
    sum_squares += b.stderr_ * b.stderr_;
  }
  // The 64 together: within 4 sigma of their mean square (4 x 4.6% = 18%).
  EXPECT_NEAR(sum_squares / 64 / (expected * expected), 1.0, 0.18);
}

// AR(1) at a = 0.9 (integrated correlation time (1+a)/(1-a) = 19 samples): the block error
// estimates sigma_mean = sigma_x sqrt((1+a) / ((1-a) n)), 4.4 times the naive sigma_x/sqrt(n).
// Blocks of 1000 samples make the block means nearly independent; what is left biases the
// variance by -2a / (L (1-a^2)) = -0.9% (L = 1000). Tolerance on the mean square over 64
// series: 4 sigma (18%, as for white noise) plus that 1%.
TEST(TimeSeries, BlockErrorOfAr1MatchesTheAnalyticError) {
  constexpr std::size_t n = 16000;
  constexpr double a = 0.9;
  const double sigma_x = 1.0 / std::sqrt(1.0 - a * a);
  const double expected = sigma_x * std::sqrt((1.0 + a) / ((1.0 - a) * n));
  double sum_squares = 0.0;
  for (int r = 0; r < 64; ++r) {
    Rng rng(200 + r);
    sum_squares += std::pow(block_average(ar1(rng, n, a), 0, n).stderr_, 2);
  }
  EXPECT_NEAR(sum_squares / 64 / (expected * expected), 1.0, 0.19);
  // The naive error would be off by a factor 19 in the square: the test tells them apart.
}

// The mean is the plain arithmetic mean of [begin, end), samples outside the 16 equal blocks
// included, bit for bit.
TEST(TimeSeries, BlockMeanIsTheArithmeticMean) {
  Rng rng(7);
  const std::vector<double> x = white_noise(rng, 1200, 0.25);
  const std::size_t begin = 37, end = 1190;  // 1153 samples: 16 blocks of 72 and 1 left over
  double sum = 0.0;
  for (std::size_t k = begin; k < end; ++k) sum += x[k];
  const BlockMean b = block_average(x, begin, end);
  EXPECT_EQ(b.mean, sum / (end - begin));
  EXPECT_EQ(b.blocks, 16);
  EXPECT_TRUE(std::isfinite(b.stderr_) && b.stderr_ > 0.0);
}

// Fewer than two samples per block (under 32 for 16 blocks) give no error: NaN and 0 blocks,
// with the mean still given; an empty window has a NaN mean too.
TEST(TimeSeries, BlockErrorNeedsTwoSamplesPerBlock) {
  Rng rng(8);
  const std::vector<double> x = white_noise(rng, 40);
  const BlockMean few = block_average(x, 0, 31);
  EXPECT_TRUE(std::isnan(few.stderr_));
  EXPECT_EQ(few.blocks, 0);
  EXPECT_TRUE(std::isfinite(few.mean));
  const BlockMean enough = block_average(x, 0, 32);
  EXPECT_EQ(enough.blocks, 16);
  EXPECT_TRUE(std::isfinite(enough.stderr_));
  const BlockMean empty = block_average(x, 10, 10);
  EXPECT_TRUE(std::isnan(empty.mean));
  EXPECT_TRUE(std::isnan(empty.stderr_));
  EXPECT_EQ(empty.blocks, 0);
}

// tracer.motion: the share of samples from `begin` on below the rest speed.
TEST(TimeSeries, MotionClassFromTheRestingShare) {
  constexpr double rest = 1e-4;
  auto series = [](int at_rest, int moving) {  // at rest first, then moving
    std::vector<double> s(at_rest, 0.0);
    s.insert(s.end(), moving, 0.05);
    return s;
  };
  const Motion flowing = classify_motion(series(0, 200), 0, rest);
  EXPECT_EQ(flowing.name, "flowing");
  EXPECT_EQ(flowing.resting_fraction, 0.0);
  const Motion stuck = classify_motion(series(95, 5), 0, rest);
  EXPECT_EQ(stuck.name, "stuck");
  EXPECT_EQ(stuck.resting_fraction, 0.95);
  std::vector<double> stick_slip;  // stick for 10 samples, slip for 10, again and again
  for (int k = 0; k < 200; ++k) stick_slip.push_back(k / 10 % 2 ? 0.02 : 3e-5);
  EXPECT_EQ(classify_motion(stick_slip, 0, rest).name, "stick-slip");
  EXPECT_EQ(classify_motion(stick_slip, 0, rest).resting_fraction, 0.5);
  // The bounds: under 10% flowing, over 90% stuck, 10% and 90% themselves stick-slip (10/100
  // and 90/100 are the doubles 0.1 and 0.9 exactly: division rounds correctly).
  EXPECT_EQ(classify_motion(series(9, 91), 0, rest).name, "flowing");
  EXPECT_EQ(classify_motion(series(10, 90), 0, rest).name, "stick-slip");
  EXPECT_EQ(classify_motion(series(90, 10), 0, rest).name, "stick-slip");
  EXPECT_EQ(classify_motion(series(91, 9), 0, rest).name, "stuck");
  // At rest means strictly below the threshold.
  EXPECT_EQ(classify_motion(std::vector<double>(50, rest), 0, rest).name, "flowing");
  // Only the steady window counts: a start at rest that MSER cut off does not.
  EXPECT_EQ(classify_motion(series(60, 100), 60, rest).name, "flowing");
  // No samples in the window: unknown.
  const Motion none = classify_motion(series(3, 3), 6, rest);
  EXPECT_EQ(none.name, "unknown");
  EXPECT_TRUE(std::isnan(none.resting_fraction));
}

// momentum_balance: F_ex (along -x) against the walls' and the plate's x-forces on the bed.
TEST(TimeSeries, MomentumBalanceFlagsEachProblem) {
  auto constant = [](double v) { return std::vector<double>(100, v); };
  // Balanced by frictional walls and the plate: ok, with the means and the residual (sixteenths
  // throughout, so every sum and mean is exact).
  std::vector<double> wall = constant(0.125);
  wall[0] = 9.0;  // before the window: not counted
  const MomentumBalance ok = momentum_balance(wall, constant(0.0625), 1, 0.1875, 0.1, true, 0.2);
  EXPECT_EQ(ok.flag, "ok");
  EXPECT_EQ(ok.f_ex, -0.1875);
  EXPECT_EQ(ok.wall_x, 0.125);
  EXPECT_EQ(ok.plate_x, 0.0625);
  EXPECT_EQ(ok.residual_x, 0.0);
  // No walls, but a plate that can take F_ex: ok.
  EXPECT_EQ(momentum_balance(constant(0.0), constant(0.2), 0, 0.2, 0.5, false, 0.2).flag, "ok");
  // Frictionless walls and mu = 0: nothing takes x-momentum, there is no steady state.
  const std::string no_sink = momentum_balance(constant(0.0), constant(0.0), 0, 0.2, 0.0, true, 0.0).flag;
  EXPECT_EQ(no_sink.rfind("F_ex exceeds what the plate can take", 0), 0u) << no_sink;
  EXPECT_NE(no_sink.find("no steady state"), std::string::npos) << no_sink;
  // Periodic y (no walls) and a plate weaker than F_ex: the same.
  EXPECT_EQ(momentum_balance(constant(0.0), constant(0.1), 0, 0.2, 0.1, false, 0.2).flag.rfind("F_ex exceeds", 0), 0u);
  // Sinks that could take it but do not yet: a residual over 10% of F_ex is "not steady";
  // 9% is ok (F_ex = 1, walls 0.89 or 0.91).
  const std::string accelerating = momentum_balance(constant(0.89), constant(0.0), 0, 1.0, 0.0, true, 0.2).flag;
  EXPECT_EQ(accelerating.rfind("not steady", 0), 0u) << accelerating;
  EXPECT_EQ(momentum_balance(constant(0.91), constant(0.0), 0, 1.0, 0.0, true, 0.2).flag, "ok");
  // A velocity-driven tracer (no F_ex) has nothing to balance against.
  EXPECT_EQ(momentum_balance(constant(0.3), constant(0.0), 0, 0.0, 0.0, true, 0.0).flag, "ok");
  // No samples in the window: nothing to judge, before any other check.
  const MomentumBalance none = momentum_balance(constant(0.0), constant(0.0), 100, 0.2, 0.0, false, 0.0);
  EXPECT_EQ(none.flag.rfind("no samples", 0), 0u) << none.flag;
  EXPECT_TRUE(std::isnan(none.wall_x) && std::isnan(none.residual_x));
}

// The steady window follows the drive: under a force drive the speed's transient is cut and
// the drag's ignored; under a velocity drive (constant speed) the drag's transient is cut.
// Made-up series: 1000 samples, a decaying transient of 20 sigma over the first 100 in one
// series, white noise in the other; the cut must pass the transient (>= 50: the bias is
// still over 5 batch-sigmas there) and keep most of the series (<= 400).
TEST(TimeSeries, SteadyWindowIsCutOnTheSeriesThatSettles) {
  dragsim::Rng rng(7);
  std::vector<double> settling, noise, constant(1000, 0.15);
  for (int k = 0; k < 1000; ++k) {
    settling.push_back(1.0 + 20.0 * std::exp(-k / 25.0) + (rng.uniform() - 0.5) * std::sqrt(12.0));
    noise.push_back(1.0 + (rng.uniform() - 0.5) * std::sqrt(12.0));
  }
  const dragsim::SteadyWindow force = dragsim::steady_window(settling, noise, false);
  EXPECT_STREQ(force.series, "tracer speed (-vx)");
  EXPECT_GE(force.begin, 50u);
  EXPECT_LE(force.begin, 400u);
  const dragsim::SteadyWindow velocity = dragsim::steady_window(constant, settling, true);
  EXPECT_STREQ(velocity.series, "drag force (fx_contact)");
  EXPECT_EQ(velocity.begin, force.begin);  // the same series, the same cut
  // Cut on the constant speed instead, the drag's transient would stay in.
  EXPECT_EQ(dragsim::steady_window(constant, settling, false).begin, 0u);
}
