// O'Hern packings: random positions at the target phi, then the harmonic overlap energy
// U = sum 0.5 delta^2 (pairs, walls, fixed tracer; unit stiffness and masses) minimised with
// FIRE 2.0 until every overlap is below max_overlap.
//
// Determinism: the output depends only on the request, never on the thread count. Each
// grain's force is summed in its own neighbour-list order (a full list, built in a fixed cell
// order); the global sums FIRE needs (F.v, |F|^2, |v|^2) are summed per fixed block of grains
// and the blocks added serially; maxima are exact in any order. No allocation in the loop
// except when the neighbour list must grow, which depends only on the configuration.
#include "engine/packing.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>

#include "engine/cell_index.hpp"
#include "engine/rng.hpp"

namespace dragsim {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Grains per reduction block: fixed, so the summation tree never depends on threads.
constexpr int kBlock = 256;

// FIRE (Bitzek et al. 2006) with the FIRE 2.0 refinements (Guenole et al. 2020): an initial
// delay before dt may shrink, a half step back on P <= 0, and a floor on dt.
struct FireParameters {
  int delay_steps = 5;            // N_min: steps with P > 0 before dt may grow
  double dt_grow = 1.1;           // f_inc
  double dt_shrink = 0.5;         // f_dec
  double alpha_start = 0.1;
  double alpha_shrink = 0.99;     // f_alpha
  // Semi-implicit Euler is stable for dt < 2 / omega_max; with unit stiffness and masses
  // omega_max^2 ~ 2 z ~ 12, so dt ~ 0.6. Measured at free-area phi 0.83: dt_max 0.5 to 0.7
  // converges in ~2e3 iterations, 0.8 or more stalls at 3e4 to 6e4 (FIRE keeps resetting).
  double dt_start = 0.05;
  double dt_max = 0.5;            // 10 dt_start
  double dt_min = 0.001;          // 0.02 dt_start
  double max_step = 0.1;          // no grain moves further per step (as LAMMPS's dmax)
};

// A minimum whose rms force per grain is below this while overlaps remain is jammed: its
// energy cannot fall further. Round-off in the forces sits near 1e-16 times a contact force.
constexpr double kJammedForceRms = 1e-12;
constexpr int kJammedChecks = 20;  // consecutive steps, so a momentary zero does not count

// Verlet skin (in d). Measured: 0.15 to 0.45 all run within 3%; the pair loop dominates.
constexpr double kSkin = 0.3;

struct Geometry {
  double box_x, box_y, half_x, half_y;
  bool walls;
  double tracer_radius, tracer_x, tracer_y;

  explicit Geometry(const PackingRequest& q)
      : box_x(q.box_x), box_y(q.box_y), half_x(0.5 * q.box_x), half_y(0.5 * q.box_y),
        walls(q.walls_y), tracer_radius(0.5 * q.tracer_diameter), tracer_x(0.5 * q.box_x),
        tracer_y(0.5 * q.box_y) {}

  // Valid while the true separation is below half the box, as it is for any neighbour.
  double image_x(double dx) const {
    if (dx > half_x) return dx - box_x;
    if (dx < -half_x) return dx + box_x;
    return dx;
  }
  double image_y(double dy) const {
    if (walls) return dy;
    if (dy > half_y) return dy - box_y;
    if (dy < -half_y) return dy + box_y;
    return dy;
  }
};

// Into [0, box): x - box*floor(x/box) can round up to box itself, so that case maps to 0.
double wrap(double x, double box) {
  if (x >= 0.0 && x < box) return x;
  double w = x - box * std::floor(x / box);
  if (w >= box || w < 0.0) w = 0.0;
  return w;
}

int cell_of(double x, double inv_width, int cells) { return clamped_cell(x * inv_width, cells); }

std::string format(const char* fmt, double a = 0, double b = 0, double c = 0, double d = 0) {
  char buf[512];
  std::snprintf(buf, sizeof buf, fmt, a, b, c, d);
  return buf;
}

struct Areas {
  double grains, box, free, phi, free_phi;
};

Areas areas_of(const PackingRequest& q) {
  Areas a{};
  const double half = 0.5 * q.grain_count;
  a.grains = half * 0.25 * kPi * (q.small_diameter * q.small_diameter +
                                  q.large_diameter * q.large_diameter);
  a.box = q.box_x * q.box_y;
  a.free = a.box - 0.25 * kPi * q.tracer_diameter * q.tracer_diameter;
  a.phi = a.grains / a.box;
  a.free_phi = a.grains / a.free;
  return a;
}

void validate(const PackingRequest& q) {
  auto fail = [](const std::string& why) { throw PackingError("make_packing: " + why); };
  if (q.grain_count <= 0) fail("grain_count must be positive");
  if (q.grain_count % 2 != 0) fail("grain_count must be even (half small, half large grains)");
  if (!(q.small_diameter > 0.0) || !(q.large_diameter > 0.0))
    fail("grain diameters must be positive");
  if (!std::isfinite(q.small_diameter) || !std::isfinite(q.large_diameter))
    fail("grain diameters must be finite");
  if (!(q.box_x > 0.0) || !(q.box_y > 0.0) || !std::isfinite(q.box_x) ||
      !std::isfinite(q.box_y))
    fail("box sides must be positive and finite");
  if (!(q.tracer_diameter >= 0.0) || !std::isfinite(q.tracer_diameter))
    fail("tracer_diameter must be zero (no tracer) or positive");
  if (!(q.max_overlap > 0.0)) fail("max_overlap must be positive");
  if (q.max_iterations <= 0) fail("max_iterations must be positive");
  const double d_max = std::max(q.small_diameter, q.large_diameter);
  // Room for a grain beside the tracer in each direction keeps the single-image tracer
  // check exact and leaves a connected free region.
  if (q.tracer_diameter > 0.0 &&
      (q.tracer_diameter + 2.0 * d_max > q.box_x || q.tracer_diameter + 2.0 * d_max > q.box_y))
    fail(format("tracer (D = %g) must be smaller than the box (%g x %g) by two grain diameters",
                q.tracer_diameter, q.box_x, q.box_y));
  // The cell list needs at least three cells along each periodic side.
  const double min_periodic_side = 3.0 * (d_max + kSkin);
  if (q.box_x < min_periodic_side || (!q.walls_y && q.box_y < min_periodic_side))
    fail(format("box (%g x %g) too small: periodic sides must be at least %g", q.box_x,
                q.box_y, min_periodic_side));
  if (q.walls_y && q.box_y < d_max) fail("box_y must exceed the largest grain diameter");
  const Areas a = areas_of(q);
  if (!(a.grains < a.free))
    fail(format("the grains' area %g does not fit in the free area %g (free-area phi %.4f)",
                a.grains, a.free, a.free_phi));
}

// What the pair loop reads of a neighbour, in one 32-byte record (two per cache line).
struct Disk {
  double x, y, radius, unused;
};

// The harmonic overlap force of one contact on a grain at separation (dx, dy) from its
// partner, added to (fx, fy); `worst` keeps the largest overlap. Coincident centres push
// along +x or -x by `side`, a fixed direction for each pair.
inline void add_overlap_force(double dx, double dy, double contact, double side, double& fx, double& fy,
                              double& worst) {
  const double d2 = dx * dx + dy * dy;
  if (d2 >= contact * contact) return;
  const double d = std::sqrt(d2);
  const double overlap = contact - d;
  worst = std::max(worst, overlap);
  if (d > 0.0) {
    const double scale = overlap / d;
    fx += scale * dx;
    fy += scale * dy;
  } else {
    fx += side * overlap;
  }
}

// Grains' state, spatially sorted once so that neighbours are close in memory.
struct Grains {
  int count = 0;
  std::vector<Disk> disk;
  std::vector<double> vx, vy, fx, fy;
};

// Full Verlet list (each pair stored on both grains, so every grain sums its own forces and
// threads never write to another grain), built from a cell list whose cells fit the largest
// grain pair plus the skin. Rows are gathered in parallel into a fixed capacity, then
// compacted. The tracer is not in the cells (it would set their size); each grain checks it
// directly.
class NeighbourList {
 public:
  NeighbourList(const Geometry& g, int n, double d_max) : g_(g) {
    const double reach = d_max + kSkin;
    cells_x_ = std::max(1, static_cast<int>(std::floor(g.box_x / reach)));
    cells_y_ = std::max(1, static_cast<int>(std::floor(g.box_y / reach)));
    inv_width_x_ = cells_x_ / g.box_x;
    inv_width_y_ = cells_y_ / g.box_y;
    cell_start_.resize(static_cast<std::size_t>(cells_x_) * cells_y_ + 1);
    cell_items_.resize(n);
    cell_index_.resize(n);
    count_.resize(n);
    start_.resize(n + 1);
    x_ref_.resize(n);
    y_ref_.resize(n);
    capacity_ = 16;
    gathered_.resize(static_cast<std::size_t>(n) * capacity_);
    index_.reserve(static_cast<std::size_t>(n) * 8);
  }

  // Wraps positions into the box (x; y too when periodic) and rebuilds the list.
  void build(Grains& s) {
    const int n = s.count;
    for (int i = 0; i < n; ++i) {
      Disk& d = s.disk[i];
      d.x = wrap(d.x, g_.box_x);
      if (!g_.walls) d.y = wrap(d.y, g_.box_y);
      x_ref_[i] = d.x;
      y_ref_[i] = d.y;
    }
    // Counting sort into cells; within a cell grains keep index order.
    std::fill(cell_start_.begin(), cell_start_.end(), 0);
    for (int i = 0; i < n; ++i) {
      const int c = cell_of(s.disk[i].y, inv_width_y_, cells_y_) * cells_x_ +
                    cell_of(s.disk[i].x, inv_width_x_, cells_x_);
      cell_index_[i] = c;
      ++cell_start_[c + 1];
    }
    std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
    next_slot_.assign(cell_start_.begin(), cell_start_.end() - 1);
    for (int i = 0; i < n; ++i) cell_items_[next_slot_[cell_index_[i]]++] = i;
    for (;;) {
      int overflow = 0;
#pragma omp parallel for schedule(static) reduction(max : overflow)
      for (int i = 0; i < n; ++i) overflow = std::max(overflow, gather(s, i));
      if (overflow <= capacity_) break;
      capacity_ = overflow + 8;  // depends only on the configuration: deterministic
      gathered_.assign(static_cast<std::size_t>(n) * capacity_, 0);
    }
    // Compact rows: the force loop then streams one short array.
    start_[0] = 0;
    for (int i = 0; i < n; ++i) start_[i + 1] = start_[i] + count_[i];
    index_.resize(start_[n]);
#pragma omp parallel for schedule(static)
    for (int i = 0; i < n; ++i)
      std::copy_n(&gathered_[static_cast<std::size_t>(i) * capacity_], count_[i],
                  &index_[start_[i]]);
  }

  // True when some grain may have come within reach of a grain not on its list.
  bool stale(double max_displacement_sq) const {
    return 4.0 * max_displacement_sq > kSkin * kSkin;
  }

  const int* begin(int i) const { return index_.data() + start_[i]; }
  const int* end(int i) const { return index_.data() + start_[i + 1]; }
  double x_ref(int i) const { return x_ref_[i]; }
  double y_ref(int i) const { return y_ref_[i]; }

 private:
  // Lists grain i's neighbours in a fixed cell order; returns how many it has (which may
  // exceed the capacity, then only the count is kept).
  int gather(const Grains& s, int i) {
    const int cx = cell_index_[i] % cells_x_, cy = cell_index_[i] / cells_x_;
    const double xi = s.disk[i].x, yi = s.disk[i].y, ri = s.disk[i].radius;
    int* out = &gathered_[static_cast<std::size_t>(i) * capacity_];
    int found = 0;
    for (int oy = -1; oy <= 1; ++oy) {
      int ny = cy + oy;
      if (ny < 0 || ny >= cells_y_) {
        if (g_.walls) continue;
        ny = (ny + cells_y_) % cells_y_;  // at least three cells: no pair is seen twice
      }
      for (int ox = -1; ox <= 1; ++ox) {
        const int nx = (cx + ox + cells_x_) % cells_x_;
        const int c = ny * cells_x_ + nx;
        for (int k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
          const int j = cell_items_[k];
          if (j == i) continue;
          const Disk& dj = s.disk[j];
          const double dx = g_.image_x(xi - dj.x);
          const double dy = g_.image_y(yi - dj.y);
          const double reach = ri + dj.radius + kSkin;
          if (dx * dx + dy * dy < reach * reach) {
            if (found < capacity_) out[found] = j;
            ++found;
          }
        }
      }
    }
    count_[i] = std::min(found, capacity_);
    return found;
  }

  const Geometry& g_;
  int cells_x_, cells_y_;
  double inv_width_x_, inv_width_y_;
  int capacity_;
  std::vector<int> cell_start_, cell_items_, cell_index_, next_slot_;
  std::vector<int> count_, gathered_;  // per grain, fixed capacity: filled in parallel
  std::vector<int> start_, index_;     // the same rows, compacted
  std::vector<double> x_ref_, y_ref_;
};

// Per-block results of the force pass, summed serially in block order.
struct BlockSums {
  std::vector<double> power, force_sq, speed_sq, max_overlap, max_speed, max_displacement_sq;
  explicit BlockSums(int blocks)
      : power(blocks), force_sq(blocks), speed_sq(blocks), max_overlap(blocks),
        max_speed(blocks), max_displacement_sq(blocks) {}
};

// Harmonic overlap forces on every grain; fills the block sums of F.v, |F|^2, |v|^2 and the
// largest overlap and speed.
void compute_forces(const Geometry& g, const NeighbourList& list, Grains& s, BlockSums& b,
                    int blocks) {
  const int n = s.count;
#pragma omp parallel for schedule(static)
  for (int blk = 0; blk < blocks; ++blk) {
    double power = 0.0, force_sq = 0.0, speed_sq = 0.0, worst = 0.0, fastest = 0.0;
    const int end = std::min(n, (blk + 1) * kBlock);
    for (int i = blk * kBlock; i < end; ++i) {
      const double xi = s.disk[i].x, yi = s.disk[i].y, ri = s.disk[i].radius;
      double fx = 0.0, fy = 0.0;
      for (const int* k = list.begin(i); k != list.end(i); ++k) {
        const int j = *k;
        const Disk& dj = s.disk[j];
        const double dx = g.image_x(xi - dj.x);
        const double dy = g.image_y(yi - dj.y);
        const double contact = ri + dj.radius;
        add_overlap_force(dx, dy, contact, (i < j) ? 1.0 : -1.0, fx, fy, worst);
      }
      if (g.walls) {
        const double below = ri - yi;
        if (below > 0.0) {
          fy += below;
          worst = std::max(worst, below);
        }
        const double above = yi + ri - g.box_y;
        if (above > 0.0) {
          fy -= above;
          worst = std::max(worst, above);
        }
      }
      if (g.tracer_radius > 0.0) {
        const double dx = g.image_x(xi - g.tracer_x);
        const double dy = g.image_y(yi - g.tracer_y);
        const double contact = ri + g.tracer_radius;
        add_overlap_force(dx, dy, contact, 1.0, fx, fy, worst);
      }
      s.fx[i] = fx;
      s.fy[i] = fy;
      const double vx = s.vx[i], vy = s.vy[i];
      power += fx * vx + fy * vy;
      force_sq += fx * fx + fy * fy;
      speed_sq += vx * vx + vy * vy;
      fastest = std::max(fastest, std::max(std::fabs(vx), std::fabs(vy)));
    }
    b.power[blk] = power;
    b.force_sq[blk] = force_sq;
    b.speed_sq[blk] = speed_sq;
    b.max_overlap[blk] = worst;
    b.max_speed[blk] = fastest;
  }
}

// One FIRE step's motion: optional half step back with the old dt, then semi-implicit Euler
// with FIRE's velocity mixing. Fills the block maxima of displacement since the list build.
struct StepCoefficients {
  bool step_back;        // P <= 0: x -= back * v, v = 0
  double back;           // 0.5 dt_previous
  double dt;             // this step's dt (after the max_step limit)
  double keep, steer;    // v <- keep v + steer F after the velocity update
};

void move(const NeighbourList& list, Grains& s, BlockSums& b, int blocks,
          const StepCoefficients& c) {
  const int n = s.count;
#pragma omp parallel for schedule(static)
  for (int blk = 0; blk < blocks; ++blk) {
    double farthest = 0.0;
    const int end = std::min(n, (blk + 1) * kBlock);
    for (int i = blk * kBlock; i < end; ++i) {
      double x = s.disk[i].x, y = s.disk[i].y, vx = s.vx[i], vy = s.vy[i];
      const double fx = s.fx[i], fy = s.fy[i];
      if (c.step_back) {
        x -= c.back * vx;
        y -= c.back * vy;
        vx = 0.0;
        vy = 0.0;
      }
      vx += c.dt * fx;
      vy += c.dt * fy;
      vx = c.keep * vx + c.steer * fx;
      vy = c.keep * vy + c.steer * fy;
      x += c.dt * vx;
      y += c.dt * vy;
      s.disk[i].x = x;
      s.disk[i].y = y;
      s.vx[i] = vx;
      s.vy[i] = vy;
      const double ux = x - list.x_ref(i), uy = y - list.y_ref(i);
      farthest = std::max(farthest, ux * ux + uy * uy);
    }
    b.max_displacement_sq[blk] = farthest;
  }
}

double sum_in_order(const std::vector<double>& v) {
  double total = 0.0;
  for (double e : v) total += e;
  return total;
}

double max_of(const std::vector<double>& v) {
  double m = 0.0;
  for (double e : v) m = std::max(m, e);
  return m;
}

[[noreturn]] void throw_jammed(const PackingRequest& q, long iterations, double overlap,
                               bool converged) {
  const Areas a = areas_of(q);
  std::string why = converged
                        ? format("FIRE reached a jammed minimum (rms force below %g) after %g "
                                 "iterations with largest overlap %.3g d",
                                 kJammedForceRms, static_cast<double>(iterations), overlap)
                        : format("FIRE did not bring the largest overlap below %g d within %g "
                                 "iterations (largest overlap reached %.3g d)",
                                 q.max_overlap, static_cast<double>(iterations), overlap);
  why += format("; target phi %.4f (free-area phi %.4f, excluding the tracer disk)", a.phi,
                a.free_phi);
  why += ". This phi is likely at or above jamming (phi_J ~ 0.84), where no overlap-free "
         "packing exists.";
  throw PackingError("make_packing: " + why, iterations);
}

// Random positions for the given radii: uniform in the box, centres outside the tracer's
// excluded disk and, with walls, within [r, box_y - r].
void place_at_random(const PackingRequest& q, const Geometry& g, const std::vector<double>& radius,
                     std::vector<double>& x_out, std::vector<double>& y_out) {
  Rng rng(q.seed);
  for (std::size_t i = 0; i < radius.size(); ++i) {
    const double r = radius[i];
    const double y_low = g.walls ? r : 0.0;
    const double y_span = g.walls ? g.box_y - 2.0 * r : g.box_y;
    const double excluded = g.tracer_radius > 0.0 ? g.tracer_radius + r : 0.0;
    for (;;) {
      const double x = g.box_x * rng.uniform();
      const double y = y_low + y_span * rng.uniform();
      const double dx = g.image_x(x - g.tracer_x), dy = g.image_y(y - g.tracer_y);
      if (dx * dx + dy * dy >= excluded * excluded) {
        x_out[i] = x;
        y_out[i] = y;
        break;
      }
    }
  }
}

void permute(std::vector<double>& v, const std::vector<int>& order) {
  std::vector<double> out(v.size());
  for (std::size_t k = 0; k < order.size(); ++k) out[k] = v[order[k]];
  v.swap(out);
}

}  // namespace

// Order of grains by cell of side about `cell` in row-major order, ties by index.
std::vector<int> spatial_order(const std::vector<double>& x, const std::vector<double>& y,
                               double box_x, double box_y, double cell) {
  const int n = static_cast<int>(x.size());
  const int cells_x = std::max(1, static_cast<int>(std::floor(box_x / cell)));
  const int cells_y = std::max(1, static_cast<int>(std::floor(box_y / cell)));
  std::vector<std::pair<long, int>> key(n);
  for (int i = 0; i < n; ++i)
    key[i] = {static_cast<long>(cell_of(y[i], cells_y / box_y, cells_y)) * cells_x +
                  cell_of(x[i], cells_x / box_x, cells_x),
              i};
  std::sort(key.begin(), key.end());
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = key[i].second;
  return order;
}

std::vector<int> memory_order(const std::vector<double>& x, const std::vector<double>& y,
                              double box_x, double box_y, bool periodic_y) {
  if (ids_run_along_y(box_x, box_y, periodic_y)) return spatial_order(y, x, box_y, box_x, 2.0);  // x runs slowest
  return spatial_order(x, y, box_x, box_y, 2.0);
}

Packing make_packing(const PackingRequest& q) {
  validate(q);
  const Geometry g(q);
  const FireParameters fire;
  const int n = q.grain_count;

  Grains s;
  s.count = n;
  {
    // Small grains first, then large; then sorted in space for the force loop's caches.
    std::vector<double> x(n), y(n), radius(n);
    for (int i = 0; i < n; ++i)
      radius[i] = 0.5 * (i < n / 2 ? q.small_diameter : q.large_diameter);
    place_at_random(q, g, radius, x, y);
    const std::vector<int> order = spatial_order(x, y, q.box_x, q.box_y, 2.0);
    s.disk.resize(n);
    for (int k = 0; k < n; ++k) s.disk[k] = {x[order[k]], y[order[k]], radius[order[k]], 0.0};
  }
  for (auto* v : {&s.vx, &s.vy, &s.fx, &s.fy}) v->assign(n, 0.0);

  const int blocks = (n + kBlock - 1) / kBlock;
  BlockSums sums(blocks);
  NeighbourList list(g, n, std::max(q.small_diameter, q.large_diameter));
  list.build(s);
  compute_forces(g, list, s, sums, blocks);

  double dt = fire.dt_start, alpha = fire.alpha_start;
  long steps_downhill = 0;  // consecutive steps with P = F.v > 0
  int jammed_checks = 0;
  long it = 0;
  for (;; ++it) {
    const double overlap = max_of(sums.max_overlap);
    if (overlap < q.max_overlap) break;
    const double power = sum_in_order(sums.power);
    const double force_sq = sum_in_order(sums.force_sq);
    const double speed_sq = sum_in_order(sums.speed_sq);
    if (std::sqrt(force_sq / n) < kJammedForceRms) {
      if (++jammed_checks >= kJammedChecks) throw_jammed(q, it, overlap, true);
    } else {
      jammed_checks = 0;
    }
    if (it >= q.max_iterations) throw_jammed(q, it, overlap, false);

    StepCoefficients c{};
    if (power > 0.0) {
      if (++steps_downhill > fire.delay_steps) {
        dt = std::min(dt * fire.dt_grow, fire.dt_max);
        alpha *= fire.alpha_shrink;
      }
    } else {
      steps_downhill = 0;
      c.step_back = true;
      c.back = 0.5 * dt;
      if (it >= fire.delay_steps) {
        dt = std::max(dt * fire.dt_shrink, fire.dt_min);
        alpha = fire.alpha_start;
      }
    }
    // No grain moves more than max_step this step (the velocity is from before the update).
    double step_dt = dt;
    const double fastest = c.step_back ? 0.0 : max_of(sums.max_speed);
    if (fastest * step_dt > fire.max_step) step_dt = fire.max_step / fastest;
    c.dt = step_dt;
    // FIRE 2.0 mixes after the velocity update: v' = v + dt F, so
    // |v'|^2 = |v|^2 + 2 dt F.v + dt^2 |F|^2 (with v = 0 after a step back).
    const double v_sq = c.step_back ? step_dt * step_dt * force_sq
                                    : speed_sq + 2.0 * step_dt * power +
                                          step_dt * step_dt * force_sq;
    c.keep = 1.0 - alpha;
    c.steer = force_sq > 0.0 ? alpha * std::sqrt(std::max(v_sq, 0.0) / force_sq) : 0.0;
    move(list, s, sums, blocks, c);
    if (list.stale(max_of(sums.max_displacement_sq))) list.build(s);
    compute_forces(g, list, s, sums, blocks);
  }

  Packing p;
  p.iterations = it;
  p.x.resize(n);
  p.y.resize(n);
  p.diameter.resize(n);
  for (int i = 0; i < n; ++i) {
    p.x[i] = wrap(s.disk[i].x, q.box_x);
    p.y[i] = g.walls ? s.disk[i].y : wrap(s.disk[i].y, q.box_y);
    p.diameter[i] = 2.0 * s.disk[i].radius;
  }
  const std::vector<int> order = memory_order(p.x, p.y, q.box_x, q.box_y, !g.walls);
  permute(p.x, order);
  permute(p.y, order);
  permute(p.diameter, order);
  p.largest_overlap = largest_overlap(q, p.x, p.y, p.diameter);
  return p;
}

// An independent check, sharing nothing with the minimiser's lists: a plain cell list of
// side >= the largest diameter (or all pairs in a small box), exact minimum images.
double largest_overlap(const PackingRequest& geometry, const std::vector<double>& x,
                       const std::vector<double>& y, const std::vector<double>& diameter) {
  const std::size_t n = x.size();
  if (y.size() != n || diameter.size() != n)
    throw PackingError("largest_overlap: x, y and diameter differ in length");
  const double lx = geometry.box_x, ly = geometry.box_y;
  const bool walls = geometry.walls_y;
  auto image = [](double d, double box) { return d - box * std::nearbyint(d / box); };
  auto pair_overlap = [&](std::size_t i, std::size_t j) {
    const double dx = image(x[i] - x[j], lx);
    const double dy = walls ? y[i] - y[j] : image(y[i] - y[j], ly);
    const double contact = 0.5 * (diameter[i] + diameter[j]);
    const double d2 = dx * dx + dy * dy;
    return d2 < contact * contact ? contact - std::sqrt(d2) : 0.0;
  };

  double worst = 0.0;
  double d_max = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double r = 0.5 * diameter[i];
    d_max = std::max(d_max, diameter[i]);
    if (walls) worst = std::max({worst, r - y[i], y[i] + r - ly});
    if (geometry.tracer_diameter > 0.0) {
      const double dx = image(x[i] - 0.5 * lx, lx);
      const double dy = walls ? y[i] - 0.5 * ly : image(y[i] - 0.5 * ly, ly);
      const double contact = r + 0.5 * geometry.tracer_diameter;
      const double d2 = dx * dx + dy * dy;
      if (d2 < contact * contact) worst = std::max(worst, contact - std::sqrt(d2));
    }
  }
  if (n == 0) return worst;

  const int cells_x = static_cast<int>(std::floor(lx / d_max));
  const int cells_y = static_cast<int>(std::floor(ly / d_max));
  if (cells_x < 3 || cells_y < 3) {
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = i + 1; j < n; ++j) worst = std::max(worst, pair_overlap(i, j));
    return worst;
  }
  std::vector<std::vector<std::size_t>> cells(static_cast<std::size_t>(cells_x) * cells_y);
  std::vector<std::size_t> home(n);
  for (std::size_t i = 0; i < n; ++i) {
    const int cx = cell_of(wrap(x[i], lx), cells_x / lx, cells_x);
    const int cy = cell_of(walls ? y[i] : wrap(y[i], ly), cells_y / ly, cells_y);
    home[i] = static_cast<std::size_t>(cy) * cells_x + cx;
    cells[home[i]].push_back(i);
  }
  for (std::size_t i = 0; i < n; ++i) {
    const int cx = static_cast<int>(home[i] % cells_x), cy = static_cast<int>(home[i] / cells_x);
    for (int oy = -1; oy <= 1; ++oy) {
      int ny = cy + oy;
      if (ny < 0 || ny >= cells_y) {
        if (walls) continue;
        ny = (ny + cells_y) % cells_y;
      }
      for (int ox = -1; ox <= 1; ++ox) {
        const int nx = (cx + ox + cells_x) % cells_x;
        for (std::size_t j : cells[static_cast<std::size_t>(ny) * cells_x + nx])
          if (j > i) worst = std::max(worst, pair_overlap(i, j));
      }
    }
  }
  return worst;
}

}  // namespace dragsim
