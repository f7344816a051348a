// Overlap-free bidisperse packings at a target area fraction (O'Hern protocol): random
// positions, then the harmonic overlap energy minimised with FIRE. Deterministic for a seed.
// Never hangs: an unreachable phi (at or above jamming) ends in PackingError after a budget.
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace dragsim {

struct PackingRequest {
  double box_x = 210.0;            // periodic in x
  double box_y = 105.0;
  bool walls_y = true;             // flat walls at y = 0 and y = box_y; else periodic in y
  double tracer_diameter = 10.0;   // 0: no tracer. The tracer sits fixed at the box centre.
  int grain_count = 0;             // even; half small, half large
  double small_diameter = 1.0;
  double large_diameter = 1.4;
  double max_overlap = 1e-6;       // stop when every overlap (pair, wall, tracer) is below this
  long max_iterations = 2000000;   // FIRE budget; exceeding it throws PackingError
  std::uint64_t seed = 1;
};

struct Packing {
  std::vector<double> x, y, diameter;  // grains only (no tracer), spatially sorted
  long iterations = 0;                 // FIRE iterations used
  double largest_overlap = 0.0;        // realised largest overlap, in d
};

struct PackingError : std::runtime_error {
  explicit PackingError(const std::string& what, long fire_iterations = 0)
      : std::runtime_error(what), iterations(fire_iterations) {}
  long iterations;  // FIRE iterations spent before the refusal (0: refused before FIRE)
};

Packing make_packing(const PackingRequest& request);

// A memory order for grains: by cell of side about `cell` in row-major order, ties by
// index. Neighbours then sit close in memory, which the force loop's caches need.
std::vector<int> spatial_order(const std::vector<double>& x, const std::vector<double>& y,
                               double box_x, double box_y, double cell);
// The grains' id order for a run: spatial_order in rows of cells, or in columns where the
// cut between two threads' halves of the ids is shorter so. Two halves of a periodic box
// meet along the middle cut and along the box's seam: rows cut 2 lx with y periodic and lx
// between walls, columns always 2 ly (x is periodic). Each thread's bodies near a cut are
// read by the other thread's pair loop, and their cache lines then move between the cores
// at every step, so a shorter cut is a cheaper step on two threads.
std::vector<int> memory_order(const std::vector<double>& x, const std::vector<double>& y,
                              double box_x, double box_y, bool periodic_y);
// Whether memory_order's ids run along y within columns (else along x within rows).
inline bool ids_run_along_y(double box_x, double box_y, bool periodic_y) {
  return 2.0 * box_y < (periodic_y ? 2.0 : 1.0) * box_x;
}

// Largest overlap of a configuration (pairs, walls and the tracer at the box centre).
double largest_overlap(const PackingRequest& geometry, const std::vector<double>& x,
                       const std::vector<double>& y, const std::vector<double>& diameter);

}  // namespace dragsim
