// Packings (O'Hern protocol with FIRE): overlap-free by an independent brute-force check,
// bitwise reproducible for a seed and any thread count, and refused at or above jamming.
#include "engine/packing.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>

namespace dragsim {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Mean grain area of the 50:50 mixture of d = 1 and d = 1.4.
constexpr double kMeanGrainArea = 0.25 * kPi * (1.0 + 1.96) / 2.0;

int grain_count_for(double phi, double lx, double ly) {
  return 2 * static_cast<int>(std::lround(phi * lx * ly / (2.0 * kMeanGrainArea)));
}

PackingRequest request(double lx, double ly, bool walls, double tracer, double phi,
                       std::uint64_t seed = 1) {
  PackingRequest q;
  q.box_x = lx;
  q.box_y = ly;
  q.walls_y = walls;
  q.tracer_diameter = tracer;
  q.grain_count = grain_count_for(phi, lx, ly);
  q.seed = seed;
  return q;
}

// O(N^2) over every pair with the periodic minimum image (x always, y without walls), plus
// walls and the tracer at the box centre. Shares no code with the packing.
double brute_force_overlap(const PackingRequest& q, const Packing& p) {
  const std::size_t n = p.x.size();
  auto image = [](double d, double box) {
    while (d > 0.5 * box) d -= box;
    while (d < -0.5 * box) d += box;
    return d;
  };
  double worst = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double ri = 0.5 * p.diameter[i];
    for (std::size_t j = i + 1; j < n; ++j) {
      const double dx = image(p.x[i] - p.x[j], q.box_x);
      const double dy = q.walls_y ? p.y[i] - p.y[j] : image(p.y[i] - p.y[j], q.box_y);
      worst = std::max(worst, ri + 0.5 * p.diameter[j] - std::sqrt(dx * dx + dy * dy));
    }
    if (q.walls_y) worst = std::max({worst, ri - p.y[i], p.y[i] + ri - q.box_y});
    if (q.tracer_diameter > 0.0) {
      const double dx = image(p.x[i] - 0.5 * q.box_x, q.box_x);
      const double dy = q.walls_y ? p.y[i] - 0.5 * q.box_y : image(p.y[i] - 0.5 * q.box_y, q.box_y);
      worst = std::max(worst, ri + 0.5 * q.tracer_diameter - std::sqrt(dx * dx + dy * dy));
    }
  }
  return worst;
}

// Everything a valid packing must satisfy, whatever the density.
void expect_valid_packing(const PackingRequest& q, const Packing& p) {
  const std::size_t n = static_cast<std::size_t>(q.grain_count);
  ASSERT_EQ(p.x.size(), n);
  ASSERT_EQ(p.y.size(), n);
  ASSERT_EQ(p.diameter.size(), n);
  // The stopping rule is the request's max_overlap (1e-6 d); a brute-force recount of the
  // same quantity must agree with it, and with the reported value to round-off.
  const double worst = brute_force_overlap(q, p);
  EXPECT_LT(worst, q.max_overlap);
  EXPECT_NEAR(p.largest_overlap, std::max(worst, 0.0), 1e-12);
  EXPECT_NEAR(largest_overlap(q, p.x, p.y, p.diameter), std::max(worst, 0.0), 1e-12);
  // Exactly half small and half large: the sizes are assigned, not drawn.
  const auto small = std::count(p.diameter.begin(), p.diameter.end(), q.small_diameter);
  const auto large = std::count(p.diameter.begin(), p.diameter.end(), q.large_diameter);
  EXPECT_EQ(small, q.grain_count / 2);
  EXPECT_EQ(large, q.grain_count / 2);
  for (std::size_t i = 0; i < n; ++i) {
    // Wrapped into the box; the walls' overlap bound keeps y inside them as well.
    EXPECT_GE(p.x[i], 0.0);
    EXPECT_LT(p.x[i], q.box_x);
    EXPECT_GE(p.y[i], 0.0);
    EXPECT_LT(p.y[i], q.box_y);
    if (q.tracer_diameter > 0.0) {
      const double dx = p.x[i] - 0.5 * q.box_x, dy = p.y[i] - 0.5 * q.box_y;
      // Outside the tracer disk: its centre is at least D/2 + r - max_overlap away.
      EXPECT_GE(std::sqrt(dx * dx + dy * dy),
                0.5 * (q.tracer_diameter + p.diameter[i]) - q.max_overlap);
    }
  }
}

double free_area_phi(const PackingRequest& q) {
  return q.grain_count * kMeanGrainArea /
         (q.box_x * q.box_y - 0.25 * kPi * q.tracer_diameter * q.tracer_diameter);
}

bool bitwise_equal(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

bool bitwise_equal(const Packing& a, const Packing& b) {
  return bitwise_equal(a.x, b.x) && bitwise_equal(a.y, b.y) &&
         bitwise_equal(a.diameter, b.diameter) && a.iterations == b.iterations;
}

TEST(Packing, LargestOverlapCountsPairsAcrossThePeriodicEdgeWallsAndTracer) {
  // Worked by hand in a 20 x 20 walled box with a D = 4 tracer at (10, 10):
  // grains at x = 0.2 and 19.7 are 0.5 apart across the x edge, contact 1.0: overlap 0.5;
  // a d = 1 grain at y = 0.45 overlaps the bottom wall by 0.05;
  // a d = 1 grain at (12.3, 10) overlaps the tracer (contact 2.5) by 0.2.
  PackingRequest q;
  q.box_x = 20.0;
  q.box_y = 20.0;
  q.walls_y = true;
  q.tracer_diameter = 4.0;
  EXPECT_DOUBLE_EQ(largest_overlap(q, {0.2, 19.7}, {5.0, 5.0}, {1.0, 1.0}), 0.5);
  EXPECT_DOUBLE_EQ(largest_overlap(q, {5.0}, {0.45}, {1.0}), 0.05);
  EXPECT_NEAR(largest_overlap(q, {12.3}, {10.0}, {1.0}), 0.2, 1e-14);
  EXPECT_EQ(largest_overlap(q, {3.0, 5.0}, {3.0, 3.0}, {1.0, 1.4}), 0.0);
  // Without walls the y edge is periodic too: y = 0.1 and 19.6 are 0.5 apart.
  q.walls_y = false;
  EXPECT_DOUBLE_EQ(largest_overlap(q, {5.0, 5.0}, {0.1, 19.6}, {1.0, 1.0}), 0.5);
}

TEST(Packing, WalledBoxWithTracerIsOverlapFree) {
  // 40 x 40 with walls and a D = 10 tracer. The tracer takes 4.9% of the box, so nominal
  // phi 0.80 is free-area phi 0.842: jammed (FIRE stops at a minimum with overlaps ~1e-2).
  // Nominal 0.76 is free-area 0.80, a moderate state below jamming.
  const PackingRequest q = request(40.0, 40.0, true, 10.0, 0.76);
  const Packing p = make_packing(q);
  std::printf("40x40 walls D=10 phi=0.76 (free %.4f): N=%d, %ld iterations\n", free_area_phi(q),
              q.grain_count, p.iterations);
  expect_valid_packing(q, p);
}

TEST(Packing, DenseSmallBoxNearJammingIsOverlapFree) {
  // 60 x 60 with walls and a D = 10 tracer at free-area phi 0.83 (nominal 0.812), as dense as
  // MODEL.md allows a small box (0.838 here already jams). Measured: 2e3 to 4e3 FIRE
  // iterations, well under a second per seed on one core; three seeds guard against luck.
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    const PackingRequest q = request(60.0, 60.0, true, 10.0, 0.8119, seed);
    ASSERT_NEAR(free_area_phi(q), 0.83, 1e-3);
    const auto start = std::chrono::steady_clock::now();
    const Packing p = make_packing(q);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("60x60 walls D=10 free phi %.4f seed %d: N=%d, %ld iterations, %.2f s\n",
                free_area_phi(q), static_cast<int>(seed), q.grain_count, p.iterations, seconds);
    expect_valid_packing(q, p);
  }
}

TEST(Packing, PeriodicInYWithTracerIsOverlapFree) {
  // No walls: the minimum image applies in y as well (checked by the brute force).
  const PackingRequest q = request(40.0, 40.0, false, 10.0, 0.78);
  const Packing p = make_packing(q);
  std::printf("40x40 periodic D=10 phi=0.78: N=%d, %ld iterations\n", q.grain_count,
              p.iterations);
  expect_valid_packing(q, p);
}

TEST(Packing, PeriodicWithoutTracerIsOverlapFree) {
  const PackingRequest q = request(30.0, 30.0, false, 0.0, 0.82);
  const Packing p = make_packing(q);
  expect_valid_packing(q, p);
}

TEST(Packing, SameSeedGivesIdenticalBitsAndAnotherSeedDiffers) {
  const PackingRequest q = request(30.0, 30.0, true, 6.0, 0.78, 7);
  const Packing a = make_packing(q);
  const Packing b = make_packing(q);
  EXPECT_TRUE(bitwise_equal(a, b));
  PackingRequest other = q;
  other.seed = 8;
  const Packing c = make_packing(other);
  EXPECT_FALSE(bitwise_equal(a.x, c.x));
  EXPECT_FALSE(bitwise_equal(a.y, c.y));
}

TEST(Packing, ThreadCountDoesNotChangeTheBits) {
  // Several 256-grain reduction blocks, so threads really split the work.
  const PackingRequest q = request(40.0, 40.0, true, 10.0, 0.76, 3);
  const int threads_before = omp_get_max_threads();
  omp_set_num_threads(1);
  const Packing one = make_packing(q);
  omp_set_num_threads(2);
  const Packing two = make_packing(q);
  omp_set_num_threads(3);
  const Packing three = make_packing(q);
  omp_set_num_threads(threads_before);
  EXPECT_TRUE(bitwise_equal(one, two));
  EXPECT_TRUE(bitwise_equal(one, three));
}

TEST(Packing, OutputIsSpatiallySorted) {
  // Row-major order of cells of side about 2: consecutive ids are neighbours in memory.
  const PackingRequest q = request(30.0, 30.0, false, 0.0, 0.75);
  const Packing p = make_packing(q);
  const int cells_x = static_cast<int>(std::floor(q.box_x / 2.0));
  const double width_x = q.box_x / cells_x;
  const double width_y = q.box_y / static_cast<int>(std::floor(q.box_y / 2.0));
  long previous = -1;
  for (std::size_t i = 0; i < p.x.size(); ++i) {
    const long cell = static_cast<long>(p.y[i] / width_y) * cells_x +
                      static_cast<long>(p.x[i] / width_x);
    EXPECT_GE(cell, previous) << "grain " << i;
    previous = cell;
  }
}

TEST(Packing, PhiAboveJammingIsRefusedQuickly) {
  // phi 0.88 > phi_J ~ 0.84: no overlap-free state exists. FIRE settles into a jammed
  // minimum (overlaps ~5e-2) and is refused there, long before the budget of 2e5: "quickly"
  // means within a tenth of the budget (the jammed-minimum test, not the budget, stops it).
  PackingRequest q = request(30.0, 30.0, false, 0.0, 0.88);
  q.max_iterations = 200000;
  try {
    make_packing(q);
    FAIL() << "expected PackingError";
  } catch (const PackingError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("jamming"), std::string::npos) << message;
    EXPECT_NE(message.find("jammed minimum"), std::string::npos) << message;  // not the budget
    EXPECT_NE(message.find("0.88"), std::string::npos) << message;  // the target phi
    EXPECT_GT(e.iterations, 0);
    EXPECT_LT(e.iterations, q.max_iterations / 10) << message;
  }
}

TEST(Packing, ExhaustedBudgetIsReportedWithThePhi) {
  PackingRequest q = request(40.0, 40.0, true, 10.0, 0.76);
  q.max_iterations = 10;
  try {
    make_packing(q);
    FAIL() << "expected PackingError";
  } catch (const PackingError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("10 iterations"), std::string::npos) << message;
    EXPECT_NE(message.find("free-area phi"), std::string::npos) << message;
    EXPECT_NE(message.find("jamming"), std::string::npos) << message;
  }
}

TEST(Packing, InvalidRequestsAreRefused) {
  const PackingRequest good = request(30.0, 30.0, true, 6.0, 0.7);
  auto refused = [](PackingRequest q) {
    EXPECT_THROW(make_packing(q), PackingError);
  };
  PackingRequest q = good;
  q.grain_count = 101;  // odd: no equal halves
  refused(q);
  q = good;
  q.grain_count = 0;
  refused(q);
  q = good;
  q.grain_count = -4;
  refused(q);
  q = good;
  q.small_diameter = 0.0;
  refused(q);
  q = good;
  q.large_diameter = -1.4;
  refused(q);
  q = good;
  q.box_x = 0.0;
  refused(q);
  q = good;
  q.tracer_diameter = 30.0;  // as wide as the box
  refused(q);
  q = good;
  q.grain_count = grain_count_for(1.05, q.box_x, q.box_y);  // more grain area than box
  refused(q);
}

// The id order of a run: rows of cells, or columns where the cut between two threads'
// halves of the ids is shorter (rows cut 2 lx with y periodic and lx between walls; columns
// always 2 ly). A grid of points, one per 2 x 2 cell, shows which: in rows y runs slowest,
// in columns x does.
TEST(Packing, MemoryOrderTakesColumnsWhereTheirCutIsShorter) {
  auto order_of = [](double lx, double ly, bool periodic_y) {
    std::vector<double> x, y;
    for (double py = 1.0; py < ly; py += 2.0)
      for (double px = 1.0; px < lx; px += 2.0) x.push_back(px), y.push_back(py);
    const std::vector<int> order = memory_order(x, y, lx, ly, periodic_y);
    std::vector<std::pair<double, double>> placed;
    for (int i : order) placed.emplace_back(x[i], y[i]);
    return placed;
  };
  auto sorted_by = [](std::vector<std::pair<double, double>> p, bool x_slowest) {
    for (std::size_t k = 1; k < p.size(); ++k) {
      const auto a = x_slowest ? std::make_pair(p[k - 1].first, p[k - 1].second) : std::make_pair(p[k - 1].second, p[k - 1].first);
      const auto b = x_slowest ? std::make_pair(p[k].first, p[k].second) : std::make_pair(p[k].second, p[k].first);
      if (!(a < b)) return false;
    }
    return true;
  };
  // Periodic y, 40 x 20: rows cut 80, columns 40, so columns (x runs slowest).
  EXPECT_TRUE(sorted_by(order_of(40.0, 20.0, true), true));
  // Periodic y, 20 x 40: rows cut 40, columns 80, so rows.
  EXPECT_TRUE(sorted_by(order_of(20.0, 40.0, true), false));
  // Walls, 40 x 30: rows cut 40, columns 60, so rows (the 210 x 105 scenes keep their ids).
  EXPECT_TRUE(sorted_by(order_of(40.0, 30.0, false), false));
  // Walls, 80 x 30: rows cut 80, columns 60, so columns.
  EXPECT_TRUE(sorted_by(order_of(80.0, 30.0, false), true));
}

}  // namespace
}  // namespace dragsim
