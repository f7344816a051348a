// Fields in the tracer frame, checked against an independent calculation from an exported
// state: counts, the mass-weighted mean velocity of a bin, and undefined (NaN) empty bins.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cfloat>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "engine/contact_list.hpp"
#include "replay/fields.hpp"
#include "replay/replay.hpp"

#include "tests/ci_scene.hpp"
#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::kDemo;
using dragsim_test::sh;

namespace fs = std::filesystem;

namespace {


std::vector<double> read_field(const std::string& path, const char* name) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t set = H5Dopen2(file, name, H5P_DEFAULT);
  const hid_t space = H5Dget_space(set);
  std::vector<double> v(static_cast<std::size_t>(H5Sget_simple_extent_npoints(space)));
  H5Dread(set, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
  H5Sclose(space);
  H5Dclose(set);
  H5Fclose(file);
  return v;
}

}  // namespace

// The replay pass advances from one wanted step to the next: a window's steps are its start,
// then every `every`, up to its end, and none after it (kNoStep ends the pass).
TEST(Fields, SampleStepsAreTheWindowsGridNotBeforeNowNorAfterItsEnd) {
  const dragsim::SampleSteps w{10, 19, 3};
  EXPECT_EQ(w.next(5), 10);   // before the window: its start
  EXPECT_EQ(w.next(10), 10);  // at its start
  EXPECT_EQ(w.next(11), 13);  // between samples: the next
  EXPECT_EQ(w.next(13), 13);  // on a sample
  EXPECT_EQ(w.next(19), 19);  // the last grid step at the end
  EXPECT_EQ(w.next(20), dragsim::kNoStep);
  EXPECT_EQ((dragsim::SampleSteps{10, 18, 3}.next(17)), dragsim::kNoStep);  // 19 is past the end
  EXPECT_EQ((dragsim::SampleSteps{14, 14, 1}.next(14)), 14);
}

TEST(Fields, OneSampleMatchesAHandCalculationFromTheExportedState) {
  const fs::path root = fs::temp_directory_path() / ("dragsim_fields_" + std::to_string(getpid()));
  fs::remove_all(root);
  const fs::path run = root / "run";
  const std::string small = dragsim_test::ci_scene_sets() + " --set tracer.force=1";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + run.string() + " --quiet --steps 800" + small +
               " --set output.checkpoint_every=400"),
            0);
  ASSERT_EQ(sh(kBinary + " fields " + run.string() + " --from 700 --to 700 --bin 2 --half-width 10"), 0);
  ASSERT_EQ(sh(kBinary + " export " + run.string() + " --step 700 --out " + (root / "s700.csv").string()), 0);
  const std::string h5 = (run / "fields/fields_700_700.h5").string();
  const auto density = read_field(h5, "number_density");
  const auto ux = read_field(h5, "velocity_x");
  ASSERT_EQ(density.size(), 100u);  // 10 x 10 bins of 2 d

  // Independent binning from the CSV: id,is_tracer,x,y,diameter,vx,vy,...
  std::ifstream in(root / "s700.csv");
  std::string line;
  std::getline(in, line);
  struct Row { double x, y, d, vx; };
  std::vector<Row> rows;
  while (std::getline(in, line)) {
    std::stringstream s(line);
    std::string c[8];
    for (auto& v : c) std::getline(s, v, ',');
    rows.push_back({std::stod(c[2]), std::stod(c[3]), std::stod(c[4]), std::stod(c[5])});
  }
  const Row tracer = rows[0];
  std::vector<double> count(100, 0), mass(100, 0), momentum(100, 0);
  for (std::size_t i = 1; i < rows.size(); ++i) {
    const double x = dragsim::minimum_image(rows[i].x - tracer.x, 40.0), y = rows[i].y - tracer.y;
    const int ix = static_cast<int>(std::floor((x + 10.0) / 2.0)), iy = static_cast<int>(std::floor((y + 10.0) / 2.0));
    if (ix < 0 || iy < 0 || ix >= 10 || iy >= 10) continue;
    const double m = rows[i].d * rows[i].d;
    count[iy * 10 + ix] += 1;
    mass[iy * 10 + ix] += m;
    momentum[iy * 10 + ix] += m * (rows[i].vx - tracer.vx);
  }
  int empty = 0, filled = 0;
  for (int k = 0; k < 100; ++k) {
    // One sample, bins of area 4: density = count / 4 exactly; velocities to rounding of the
    // 17-digit CSV (1e-12 relative).
    EXPECT_DOUBLE_EQ(density[k], count[k] / 4.0) << "bin " << k;
    if (count[k] == 0) {
      EXPECT_TRUE(std::isnan(ux[k])) << "an empty bin has no velocity: bin " << k;
      ++empty;
    } else {
      EXPECT_NEAR(ux[k], momentum[k] / mass[k], 1e-12 * (1.0 + std::fabs(ux[k]))) << "bin " << k;
      ++filled;
    }
  }
  EXPECT_GT(empty, 0) << "the tracer's own bins are empty";
  EXPECT_GT(filled, 50);
  for (const char* ext : {".xmf", ".json"}) EXPECT_TRUE(fs::exists(run / ("fields/fields_700_700" + std::string(ext))));
  // An ensemble of two identical runs averages to the same fields (per sample, per area).
  fs::copy(run, root / "copy", fs::copy_options::recursive);
  fs::remove_all(root / "copy/fields");
  ASSERT_EQ(sh(kBinary + " fields " + (root / "copy").string() + " " + run.string() +
               " --from 700 --to 700 --bin 2 --half-width 10"),
            0);
  const auto ensemble = read_field((root / "copy/fields/fields_700_700.h5").string(), "number_density");
  for (int k = 0; k < 100; ++k) EXPECT_DOUBLE_EQ(ensemble[k], density[k]) << "bin " << k;
  fs::remove_all(root);
}

// ---- Closed forms on hand-built states: FieldObserver::observe on a Simulation built here
// (forces evaluated at construction), and the wall forces it reads.

namespace {

using dragsim::Bodies;
using dragsim::FieldMaps;
using dragsim::Model;
using dragsim::Simulation;
using dragsim::YBoundary;

Model still_model(double lx, double ly, YBoundary y_boundary) {
  Model m;
  m.box_x = lx;
  m.box_y = ly;
  m.y_boundary = y_boundary;
  m.tracer_force = 0.0;
  return m;
}

// `samples` observations of the same state on a grid of `bin` over [-half_width, half_width]^2.
FieldMaps observed(const Simulation& sim, double bin, double half_width, int samples = 1) {
  dragsim::FieldObserver fields(dragsim::FieldOptions{0, 0, 1, bin, half_width, 1});
  fields.begin_run("hand-built", sim, "none");
  for (int s = 0; s < samples; ++s) fields.observe("hand-built", sim);
  return fields.maps();
}

struct Tensor { double xx = 0, xy = 0, yx = 0, yy = 0; };

// Sum over bins of the contact stress times bin area: the whole grid's contact virial per sample.
Tensor grid_virial(const FieldMaps& m, double bin) {
  Tensor t;
  for (std::size_t k = 0; k < m.contact_xx.size(); ++k) {
    t.xx += m.contact_xx[k] * bin * bin;
    t.xy += m.contact_xy[k] * bin * bin;
    t.yx += m.contact_yx[k] * bin * bin;
    t.yy += m.contact_yy[k] * bin * bin;
  }
  return t;
}

}  // namespace

// Six grains in one 5 x 5 bin, none touching (so forces play no part): in the tracer's frame
// the flow is u, with fluctuations +-(a, 0) on two small grains, +-(0, b) on two large ones
// (m = 1.96) and +-(c, -c) on two more small ones. Equal masses in each pair, so the
// mass-weighted mean is exactly u, and S = sum m (v-u)(v-u) has
// S_xx = 2a^2 + 2c^2, S_yy = 2(1.96)b^2 + 2c^2, S_xy = -2c^2. Then T = (S_xx + S_yy)/2/6 and
// P_kin = S / A_bin. The tracer moves at V, and lab velocities are V + u + fluctuation. The
// state is observed twice, so the maps' division by the sample count is exercised.
TEST(FieldsClosedForm, TemperatureAndKineticPressureOfAPrescribedVelocityDistribution) {
  const double V[2] = {-0.3, 0.1}, u[2] = {0.2, -0.05}, a = 0.04, b = 0.03, c = 0.02;
  const double tx = 20.0, ty = 20.0;
  Bodies bodies;
  bodies.add(tx, ty, 2.0, 4.0);
  bodies.vx[0] = V[0];
  bodies.vy[0] = V[1];
  struct Grain { double x, y, d, dvx, dvy; };
  // Relative positions inside the bin [5, 10)^2 (the grid's bin (4, 4) at half-width 15),
  // 1.75 apart at least: no two touch (reach 1.4 at most), nor the tracer (radius 1).
  const Grain grains[] = {{5.5, 5.75, 1.0, a, 0.0},   {7.25, 5.75, 1.0, -a, 0.0}, {5.5, 8.25, 1.4, 0.0, b},
                          {7.25, 8.25, 1.4, 0.0, -b}, {9.0, 5.75, 1.0, c, -c},    {9.0, 8.25, 1.0, -c, c}};
  for (const Grain& g : grains) {
    bodies.add(tx + g.x, ty + g.y, g.d, g.d * g.d);
    bodies.vx.back() = V[0] + u[0] + g.dvx;
    bodies.vy.back() = V[1] + u[1] + g.dvy;
  }
  Simulation sim(still_model(40.0, 40.0, YBoundary::periodic), std::move(bodies), true);
  ASSERT_EQ(sim.touching_pairs(), 0);
  const double bin = 5.0, area = bin * bin;
  const FieldMaps m = observed(sim, bin, 15.0, 2);
  ASSERT_EQ(m.side, 6);
  ASSERT_EQ(m.samples, 2);
  const std::size_t k = 4 * 6 + 4;
  const double sxx = 2 * a * a + 2 * c * c, syy = 2 * 1.96 * b * b + 2 * c * c, sxy = -2 * c * c;
  // Velocities: (V + u + dv) - V differs from u + dv by an ulp or two of |V| ~ 0.3 (1e-16);
  // the mean of six such: 1e-15 covers it.
  EXPECT_NEAR(m.velocity_x[k], u[0], 1e-15);
  EXPECT_NEAR(m.velocity_y[k], u[1], 1e-15);
  // The maps take S = sum m v v - M u u (one pass), which cancels: its round-off is a few ulp
  // of sum m |v - V|^2 (~0.6 here), not of S (~0.01). 64 ulp of that bounds it.
  double raw = 0.0;
  for (const Grain& g : grains) raw += g.d * g.d * ((u[0] + g.dvx) * (u[0] + g.dvx) + (u[1] + g.dvy) * (u[1] + g.dvy));
  const double tol = 64 * DBL_EPSILON * raw;
  EXPECT_NEAR(m.temperature[k], (sxx + syy) / 2.0 / 6.0, tol / 6.0);
  EXPECT_NEAR(m.kinetic_xx[k], sxx / area, tol / area);
  EXPECT_NEAR(m.kinetic_yy[k], syy / area, tol / area);
  EXPECT_NEAR(m.kinetic_xy[k], sxy / area, tol / area);
  // Counts and areas per sample and per area: ratios of exact sums, so round-off only.
  EXPECT_NEAR(m.number_density[k], 6.0 / area, 1e-15);
  EXPECT_NEAR(m.area_fraction[k], M_PI * (4 * 0.25 + 2 * 0.49) / area, 1e-15);
  // Every other bin is empty: no velocity, temperature or kinetic pressure (NaN), no contacts.
  for (std::size_t q = 0; q < m.temperature.size(); ++q) {
    EXPECT_EQ(m.contact_xx[q] + m.contact_yy[q] + m.contact_xy[q] + m.contact_yx[q], 0.0) << "bin " << q;
    if (q == k) continue;
    EXPECT_EQ(m.number_density[q], 0.0) << "bin " << q;
    EXPECT_TRUE(std::isnan(m.velocity_x[q]) && std::isnan(m.temperature[q]) && std::isnan(m.kinetic_xx[q]))
        << "bin " << q;
  }
}

// A static square lattice of unit grains (m = 1), spacing s = 0.9 < d, periodic in x and y,
// k_n = 1, at rest (the dashpot and the tangential spring give nothing). Each grain has 4
// contacts of force k delta, delta = d - s, along +-x and +-y. The virial per grain is
// sum over its 2 pairs along x of s (k delta) in xx (likewise yy), so over the cell s^2:
// P_xx = P_yy = k delta / s, P_xy = P_yx = 0, and the pressure is k delta / s too. The tracer
// is one lattice site, a grain like the others (d = 1, m = 1), so the lattice is undisturbed.
// With bins of side s centred on the sites, each bin holds one grain and its own four
// branches of length s/2 (equal grains: R - delta/2 = s/2): every bin, the tracer's
// included, has the closed form.
TEST(FieldsClosedForm, ContactPressureOfAStaticSquareLatticeIsKDeltaOverS) {
  const int n = 7;
  const double s = 0.9, delta = 1.0 - s;
  Bodies bodies;
  bodies.add((3 + 0.5) * s, (3 + 0.5) * s, 1.0, 1.0);  // the tracer: site (3, 3)
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      if (i != 3 || j != 3) bodies.add((i + 0.5) * s, (j + 0.5) * s, 1.0, 1.0);
  Simulation sim(still_model(n * s, n * s, YBoundary::periodic), std::move(bodies), true);
  ASSERT_EQ(sim.touching_pairs(), 2 * n * n);
  const FieldMaps m = observed(sim, s, 3.5 * s);
  ASSERT_EQ(m.side, n);
  // Positions (i + 1/2) s carry ~1e-15 of rounding, so the overlap 0.1 and the force are
  // known to ~1e-14 relative; 1e-12 relative to k delta / s is round-off.
  const double p = 1.0 * delta / s, tol = 1e-12 * p;
  const int tracer_bin = 3 * n + 3;
  for (int k = 0; k < n * n; ++k) {
    EXPECT_NEAR(m.contact_xx[k], p, tol) << "bin " << k;
    EXPECT_NEAR(m.contact_yy[k], p, tol) << "bin " << k;
    EXPECT_NEAR(m.contact_xy[k], 0.0, tol) << "bin " << k;
    EXPECT_NEAR(m.contact_yx[k], 0.0, tol) << "bin " << k;
    if (k == tracer_bin) {  // the tracer is no grain: its bin has its contacts but no density
      EXPECT_EQ(m.number_density[k], 0.0);
      EXPECT_TRUE(std::isnan(m.temperature[k]));
      continue;
    }
    EXPECT_NEAR(m.number_density[k], 1.0 / (s * s), 1e-12) << "bin " << k;  // one grain per s^2: round-off
    EXPECT_EQ(m.kinetic_xx[k], 0.0) << "at rest";
    EXPECT_EQ(m.temperature[k], 0.0) << "at rest";
  }
  const Tensor w = grid_virial(m, s);
  EXPECT_NEAR(0.5 * (w.xx + w.yy) / (n * s * n * s), p, tol) << "pressure = trace / 2 over the box";
}

// A static triangular lattice (6 contacts per grain, 3 pairs per grain along 0, 60 and 120
// degrees), spacing s = 0.95, cell area (sqrt 3 / 2) s^2. Per grain the virial is
// s k delta (cos^2 sum = 3/2 in xx and in yy, cos sin sum = 0), so P_xx = P_yy =
// (3/2) s k delta / ((sqrt 3 / 2) s^2) = sqrt(3) k delta / s, isotropic, P_xy = P_yx = 0.
// The tracer is again one lattice site; the grid (half-width 4) covers the whole
// 5.7 x 4.94 box, so the sum over bins is the box's whole virial.
TEST(FieldsClosedForm, ContactPressureOfAStaticTriangularLatticeIsSqrt3KDeltaOverS) {
  const int nx = 6, ny = 6;
  const double s = 0.95, h = s * std::sqrt(3.0) / 2.0, delta = 1.0 - s;
  Bodies bodies;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) bodies.add((i + 0.25 + 0.5 * (j % 2)) * s, (j + 0.5) * h, 1.0, 1.0);
  Simulation sim(still_model(nx * s, ny * h, YBoundary::periodic), std::move(bodies), true);  // tracer: site (0, 0)
  ASSERT_EQ(sim.touching_pairs(), 3 * nx * ny);
  const double bin = 1.0;
  const FieldMaps m = observed(sim, bin, 4.0);
  double binned = 0.0;
  for (double d : m.number_density) binned += d * bin * bin;
  ASSERT_NEAR(binned, nx * ny - 1.0, 1e-12) << "every grain is on the grid";
  const Tensor w = grid_virial(m, bin);
  const double area = nx * s * ny * h, p = std::sqrt(3.0) * delta / s;
  // The overlaps are known to ~1e-14 relative (positions rounded to ~1e-15, and h to an
  // ulp); 1e-12 relative to p is round-off.
  EXPECT_NEAR(w.xx / area, p, 1e-12 * p);
  EXPECT_NEAR(w.yy / area, p, 1e-12 * p);
  EXPECT_NEAR(w.xy / area, 0.0, 1e-12 * p);
  EXPECT_NEAR(w.yx / area, 0.0, 1e-12 * p);
}

// A random small packing between walls, frictional and moving (dashpots and tangential
// springs at work, three steps run), with the tracer touching grains and grains touching both
// walls. The grid covers the whole box, so the sum over bins of contact stress x bin area x
// samples must be the state's whole contact virial, summed here apart from the binning (the
// forces are the engine's own force_chain and wall_contacts, so what this checks is the
// branch split and the binning, not the forces):
//   sum over force-chain pairs of r_ij (x) f_ij  +  sum over wall contacts of (r_i - c) (x) f,
// with f = f_n n + f_t t, t = e_z x n, and for a wall c the foot of the body's centre on the
// wall plane (y = 0 or L_y; the convention that makes the box's total the wall pressure, see
// the next test).
TEST(FieldsClosedForm, GridSumOfContactStressIsTheTotalVirialWithTracerAndWalls) {
  const double lx = 16.0, ly = 12.0, tracer_d = 4.0;
  Model model = still_model(lx, ly, YBoundary::walls);
  model.tracer_force = 0.3;
  std::uint64_t state = 2024;
  auto uniform = [&]() {  // in [0, 1)
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * 0x1.0p-53;
  };
  Bodies bodies;
  bodies.add(0.5 * lx, 0.5 * ly, tracer_d, tracer_d * tracer_d);
  for (int j = 0; j < 12; ++j)
    for (int i = 0; i < 16; ++i) {
      const double x = 0.5 + i + 0.2 * (uniform() - 0.5);
      const double y = 0.4 + j * (ly - 0.8) / 11.0 + (j == 0 || j == 11 ? 0.0 : 0.2 * (uniform() - 0.5));
      if (std::hypot(x - 0.5 * lx, y - 0.5 * ly) < 0.5 * tracer_d + 0.2) continue;  // some overlap the tracer
      const double d = uniform() < 0.5 ? 1.0 : 1.4;
      bodies.add(x, y, d, d * d);
      bodies.vx.back() = 0.1 * (uniform() - 0.5);
      bodies.vy.back() = 0.1 * (uniform() - 0.5);
      bodies.omega.back() = 0.1 * (uniform() - 0.5);
    }
  const std::size_t n = bodies.size();
  Simulation sim(model, std::move(bodies), true);
  sim.run(3);
  const double bin = 2.0;
  const FieldMaps m = observed(sim, bin, 10.0);
  double binned = 0.0;
  for (double d : m.number_density) binned += d * bin * bin;
  ASSERT_NEAR(binned, n - 1.0, 1e-12) << "the grid covers the box: every grain is on it";

  std::vector<dragsim::ChainContact> chain;
  std::vector<dragsim::WallContact> walls;
  sim.force_chain(chain);
  sim.wall_contacts(walls);
  Tensor all, grains, scale;  // scale: sum of |terms|, for the tolerance
  auto add = [&](Tensor& t, double lx_, double ly_, double fx, double fy) {
    t.xx += lx_ * fx;
    t.xy += lx_ * fy;
    t.yx += ly_ * fx;
    t.yy += ly_ * fy;
  };
  int tracer_contacts = 0, bottom = 0, top = 0;
  for (const dragsim::ChainContact& c : chain) {
    double dx, dy;
    sim.separation(c.first, c.second, dx, dy);
    const double r = std::hypot(dx, dy), nx = dx / r, ny = dy / r;
    const double fx = c.normal_force * nx - c.tangential_force * ny, fy = c.normal_force * ny + c.tangential_force * nx;
    add(all, dx, dy, fx, fy);
    add(scale, std::fabs(dx), std::fabs(dy), std::fabs(fx), std::fabs(fy));
    if (c.first == 0) ++tracer_contacts;
    else add(grains, dx, dy, fx, fy);
  }
  const auto& b = sim.bodies();
  for (const dragsim::WallContact& w : walls) {
    const bool at_bottom = w.wall == dragsim::kBottomWall;
    (at_bottom ? bottom : top)++;
    const double ny = at_bottom ? 1.0 : -1.0;  // n into the body; t = e_z x n = (-n_y, 0)
    const double fx = -ny * w.tangential_force, fy = ny * w.normal_force;
    const double ly_ = at_bottom ? b.y[w.body] : b.y[w.body] - ly;  // r_i - c, c on the wall plane
    add(all, 0.0, ly_, fx, fy);
    add(scale, 0.0, std::fabs(ly_), std::fabs(fx), std::fabs(fy));
  }
  ASSERT_GE(tracer_contacts, 3);
  ASSERT_GE(bottom, 5);
  ASSERT_GE(top, 5);
  const Tensor grid = grid_virial(m, bin);
  // The same products summed in another order (per bin, then over bins): round-off, a few
  // ulp of the sum of the terms' magnitudes; 1e-13 of it is ample and far below any term.
  EXPECT_NEAR(grid.xx, all.xx, 1e-13 * scale.xx);
  EXPECT_NEAR(grid.xy, all.xy, 1e-13 * scale.xy);
  EXPECT_NEAR(grid.yx, all.yx, 1e-13 * scale.yx);
  EXPECT_NEAR(grid.yy, all.yy, 1e-13 * scale.yy);
  // The tracer's and the walls' contacts are really in the sum: without them it is off by
  // far more than the tolerance (here by several percent of the trace).
  EXPECT_GT(std::fabs((all.xx + all.yy) - (grains.xx + grains.yy)), 0.01 * std::fabs(all.xx + all.yy));
  EXPECT_GT(std::fabs(all.xy - grains.xy), 1e3 * 1e-13 * scale.xy) << "tangential forces reach the off-diagonals";
}

// A static column of n unit grains between the walls, spacing s = d - delta, the end grains
// overlapping their walls by delta too: every contact, pair or wall, carries k delta, and the
// box height is L_y = 2(R - delta) + (n - 1) s. The column's contact virial is then
// (n - 1) s k delta (pairs) + 2 (R - delta) k delta (walls, branch to the wall plane)
// = L_y k delta, so the box's mean stress P_yy = k delta / L_x is the force per length on the
// walls. The tracer is the bottom grain, a grain like the others.
TEST(FieldsClosedForm, WallBranchesMakeTheBoxStressTheWallPressure) {
  const int n = 4;
  const double delta = 0.1, s = 1.0 - delta, lx = 4.0, ly = 2 * (0.5 - delta) + (n - 1) * s;
  Bodies bodies;
  for (int j = 0; j < n; ++j) bodies.add(2.0, 0.5 - delta + j * s, 1.0, 1.0);
  Simulation sim(still_model(lx, ly, YBoundary::walls), std::move(bodies), true);
  std::vector<dragsim::WallContact> walls;
  sim.wall_contacts(walls);
  ASSERT_EQ(walls.size(), 2u);
  for (const auto& w : walls) EXPECT_NEAR(w.normal_force, delta, 1e-15) << "k delta at the wall " << w.wall;
  const FieldMaps m = observed(sim, 1.0, 4.0);
  const Tensor w = grid_virial(m, 1.0);
  // Positions are sums of a few rounded terms: the overlaps are known to ~1e-15 absolute,
  // i.e. 1e-14 relative; 1e-12 relative is round-off.
  EXPECT_NEAR(w.yy / (lx * ly), delta / lx, 1e-12 * delta / lx);
  EXPECT_NEAR(w.xx, 0.0, 1e-15);
  EXPECT_NEAR(w.xy, 0.0, 1e-15);
  EXPECT_NEAR(w.yx, 0.0, 1e-15);
}

// Simulation::wall_contacts on single grains with known overlaps and velocities, k_n = 2:
// f_n = k overlap - eta_n v.n (v.n = v_y at the bottom, n = +e_y; -v_y at the top, n = -e_y),
// the tangential force from the first spring increment, xi = slip dt, as
// f_t = -k_t xi - eta_t slip, or Coulomb's mu |f_n| when that is more; slip = v.t - R omega,
// t = e_z x n (-e_x at the bottom, +e_x at the top).
TEST(FieldsWallContacts, NormalAndTangentialForcesOfGrainsOnTheWallsAndNoneOffThem) {
  Model model = still_model(32.0, 10.0, YBoundary::walls);
  model.normal_stiffness = 2.0;
  model.tracer_force = 0.3;  // an external force on the tracer, which wall_contacts must remove
  const double ly = model.box_y, k = model.normal_stiffness, eta = model.normal_damping;
  const double kt = model.tangential_stiffness, eta_t = model.tangential_damping, mu = model.wall_friction;
  struct Case { double x, y, d, vx, vy, omega; };
  const Case cases[] = {
      {3.0, 0.9, 2.0, 0, 0, 0},             // 0 the tracer, at rest on the bottom wall
      {7.0, 0.45, 1.0, 0, 0, 0},            // 1 at rest, bottom
      {11.0, 0.4, 1.0, 0.1, -0.05, 0.1},    // 2 moving into the bottom wall, sticking
      {15.0, ly - 0.6, 1.4, 1.0, 0.05, 0},  // 3 moving into the top wall, sliding
      {19.0, ly - 0.45, 1.0, 0, 0, 0},      // 4 at rest, top
      {23.0, 0.45, 1.0, 0, 0, 0},           // 5 at rest, bottom, pressed by 6
      {23.0, 1.35, 1.0, 0, 0, 0},           // 6 on 5, off the wall
      {27.0, 5.0, 1.0, 0.1, 0.1, 0},        // 7 in the middle
      {30.0, 0.5, 1.0, 0, 0, 0},            // 8 just touching: zero overlap is no contact
  };
  Bodies bodies;
  for (const Case& c : cases) {
    bodies.add(c.x, c.y, c.d, c.d * c.d);
    bodies.vx.back() = c.vx;
    bodies.vy.back() = c.vy;
    bodies.omega.back() = c.omega;
  }
  Simulation sim(model, std::move(bodies), true);
  ASSERT_EQ(sim.touching_pairs(), 1);  // 5-6 only
  std::vector<dragsim::WallContact> walls;
  sim.wall_contacts(walls);
  ASSERT_EQ(walls.size(), 6u);
  const std::uint32_t expected_wall[] = {dragsim::kBottomWall, dragsim::kBottomWall, dragsim::kBottomWall,
                                         dragsim::kTopWall, dragsim::kTopWall, dragsim::kBottomWall};
  double wall_x = 0.0;
  for (std::uint32_t i = 0; i < 6; ++i) {
    const Case& c = cases[i];
    const bool bottom = expected_wall[i] == dragsim::kBottomWall;
    const double r = 0.5 * c.d;
    const double overlap = bottom ? r - c.y : c.y + r - ly;
    const double vn = bottom ? c.vy : -c.vy, slip = (bottom ? -c.vx : c.vx) - r * c.omega;
    const double fn = k * overlap - eta * vn;
    double ft = -kt * slip * model.dt - eta_t * slip;
    if (std::fabs(ft) > mu * std::fabs(fn)) ft = std::copysign(mu * std::fabs(fn), ft);
    EXPECT_EQ(walls[i].body, i);
    EXPECT_EQ(walls[i].wall, expected_wall[i]) << "body " << i;
    // The engine sums the same terms; wall_contacts takes them back out of the body's total
    // (pair and external forces subtracted), which costs an ulp or two of those: 1e-15.
    EXPECT_NEAR(walls[i].normal_force, fn, 1e-15) << "body " << i;
    EXPECT_NEAR(walls[i].tangential_force, ft, 1e-15) << "body " << i;
    wall_x += bottom ? -walls[i].tangential_force : walls[i].tangential_force;
  }
  EXPECT_GT(walls[2].tangential_force, 0.0) << "sticking: opposes the slip, below Coulomb's limit";
  EXPECT_LT(std::fabs(walls[2].tangential_force), mu * walls[2].normal_force);
  EXPECT_NEAR(walls[3].tangential_force, -mu * walls[3].normal_force, 1e-15) << "sliding: on Coulomb's limit";
  // The engine's own x-momentum sink (summed in the gather) agrees: round-off.
  EXPECT_NEAR(sim.force_balance().wall_x, wall_x, 1e-15);
}

// A restored engine has no force evaluation until it steps: wall_contacts refuses it (with
// empty pair buffers the whole body force would pass for the wall's), and answers after a step.
TEST(FieldsWallContacts, ARestoredEngineRefusesUntilItSteps) {
  using namespace dragsim;
  Model m = still_model(20.0, 20.0, YBoundary::walls);
  Bodies b;
  b.add(10.0, 0.45, 1.0, 1.0);  // pressed 0.05 into the bottom wall
  b.add(5.0, 10.0, 1.0, 1.0);
  Simulation live(m, std::move(b), false);
  std::vector<WallContact> walls;
  live.wall_contacts(walls);
  ASSERT_EQ(walls.size(), 1u);
  Simulation restored = Simulation::restore(m, live.snapshot(), false);
  EXPECT_THROW(restored.wall_contacts(walls), std::logic_error);
  restored.step();
  EXPECT_NO_THROW(restored.wall_contacts(walls));
  EXPECT_EQ(walls.size(), 1u);
}

// The branch split, bin by bin, with a tracer larger than the grain: tracer (R = 3) at the
// origin, grain (R = 0.5) 3.4 to its right, overlap delta = 0.1, at rest, k_n = 1, so the
// pair pushes with f = k delta = 0.1 along the line of centres. The grain's bin gets its own
// branch (R_g - delta/2) f = 0.45 x 0.1 and the tracer's bin the tracer's (R_t - delta/2) f =
// 2.95 x 0.1 (1 x 1 bins, one sample), nothing elsewhere; the two add to r f = 3.4 x 0.1.
TEST(FieldsClosedForm, EachBodysBranchGoesToItsOwnBin) {
  Bodies b;
  b.add(10.0, 10.0, 6.0, 36.0);   // the tracer, D = 6
  b.add(13.4, 10.0, 1.0, 1.0);    // the grain
  Simulation sim(still_model(20.0, 20.0, YBoundary::periodic), std::move(b), true);
  const FieldMaps m = observed(sim, 1.0, 5.0);
  const int side = m.side;
  auto at = [&](double x, double y) { return static_cast<std::size_t>(std::floor(y + 5.0) * side + std::floor(x + 5.0)); };
  const std::size_t tracer = at(0.0, 0.0), grain = at(3.4, 0.0);
  // delta is a difference of coordinates near 10 (round-off ~2e-15), times a branch below 3.
  EXPECT_NEAR(m.contact_xx[tracer], 2.95 * 0.1, 1e-14);
  EXPECT_NEAR(m.contact_xx[grain], 0.45 * 0.1, 1e-14);
  EXPECT_GT(m.contact_xx[tracer], 6.0 * m.contact_xx[grain]);  // not a half-and-half split
  double rest = 0.0;
  for (std::size_t k = 0; k < m.contact_xx.size(); ++k) {
    if (k != tracer && k != grain) rest += std::fabs(m.contact_xx[k]);
    rest += std::fabs(m.contact_xy[k]) + std::fabs(m.contact_yx[k]) + std::fabs(m.contact_yy[k]);
  }
  EXPECT_EQ(rest, 0.0);
}
