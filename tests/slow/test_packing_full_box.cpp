// The paper's full box: 210 x 105, walls, D = 10 tracer at the centre, phi = 0.835
// (N = 15,840, free-area phi 0.8380). Slow: FIRE needs ~5e4 iterations here.
//
// Measured (seed 1, -O2, one OpenMP thread on a shared 2-core AMD EPYC VM): 50,332 FIRE
// iterations, 46 s wall (32 s CPU); largest overlap 1.0e-6 d at the stop. LAMMPS: ~8 CPU-min.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include "engine/packing.hpp"

namespace dragsim {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Cell-based check independent of the packing code: cells of side 1.4 (the largest contact
// distance), each pair seen once from the lower-indexed grain, periodic in x, walls in y.
double independent_largest_overlap(const PackingRequest& q, const Packing& p) {
  const int n = static_cast<int>(p.x.size());
  const int cells_x = static_cast<int>(q.box_x / 1.4), cells_y = static_cast<int>(q.box_y / 1.4);
  std::vector<std::vector<int>> cells(cells_x * cells_y);
  auto cell_x = [&](double x) {
    return std::min(cells_x - 1, static_cast<int>(x / q.box_x * cells_x));
  };
  auto cell_y = [&](double y) {
    return std::min(cells_y - 1, static_cast<int>(y / q.box_y * cells_y));
  };
  for (int i = 0; i < n; ++i) cells[cell_y(p.y[i]) * cells_x + cell_x(p.x[i])].push_back(i);
  double worst = 0.0;
  for (int i = 0; i < n; ++i) {
    const double ri = 0.5 * p.diameter[i];
    worst = std::max({worst, ri - p.y[i], p.y[i] + ri - q.box_y});
    const double tx = p.x[i] - 0.5 * q.box_x, ty = p.y[i] - 0.5 * q.box_y;
    worst = std::max(worst, ri + 0.5 * q.tracer_diameter - std::sqrt(tx * tx + ty * ty));
    const int cx = cell_x(p.x[i]), cy = cell_y(p.y[i]);
    for (int ny = std::max(0, cy - 1); ny <= std::min(cells_y - 1, cy + 1); ++ny)
      for (int ox = -1; ox <= 1; ++ox)
        for (int j : cells[ny * cells_x + (cx + ox + cells_x) % cells_x]) {
          if (j <= i) continue;
          double dx = p.x[i] - p.x[j];
          if (dx > 0.5 * q.box_x) dx -= q.box_x;
          if (dx < -0.5 * q.box_x) dx += q.box_x;
          const double dy = p.y[i] - p.y[j];
          worst = std::max(worst, ri + 0.5 * p.diameter[j] - std::sqrt(dx * dx + dy * dy));
        }
  }
  return worst;
}

TEST(PackingFullBox, PaperBoxAtPhi0835IsOverlapFree) {
  PackingRequest q;  // defaults: 210 x 105, walls, D = 10
  const double mean_grain_area = 0.25 * kPi * (1.0 + 1.96) / 2.0;
  q.grain_count =
      2 * static_cast<int>(std::lround(0.835 * q.box_x * q.box_y / (2.0 * mean_grain_area)));
  ASSERT_EQ(q.grain_count, 15840);
  q.seed = 1;
  const auto start = std::chrono::steady_clock::now();
  const Packing p = make_packing(q);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("210x105 walls D=10 phi=0.835: N=%d, %ld iterations, %.1f s\n", q.grain_count,
              p.iterations, seconds);
  // The request's stopping rule (1e-6 d), recounted independently.
  const double worst = independent_largest_overlap(q, p);
  EXPECT_LT(worst, q.max_overlap);
  EXPECT_NEAR(p.largest_overlap, std::max(worst, 0.0), 1e-12);
  for (std::size_t i = 0; i < p.x.size(); ++i) {
    EXPECT_TRUE(p.x[i] >= 0.0 && p.x[i] < q.box_x && p.y[i] >= 0.0 && p.y[i] < q.box_y) << i;
  }
  EXPECT_EQ(std::count(p.diameter.begin(), p.diameter.end(), 1.0), q.grain_count / 2);
}

}  // namespace
}  // namespace dragsim
