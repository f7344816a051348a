// Fields in the tracer frame, checked against an independent calculation from an exported
// state: counts, the mass-weighted mean velocity of a bin, and undefined (NaN) empty bins.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "engine/contact_list.hpp"
#include "replay/replay.hpp"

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

// The analyses advance from one sampled step to the next: the first one at or after the
// replayed step, then every `every`.
TEST(Fields, FirstSampledStepIsTheWindowsFirstStepNotBeforeNow) {
  EXPECT_EQ(dragsim::first_sampled_step(5, 10, 3), 10);   // before the window: its start
  EXPECT_EQ(dragsim::first_sampled_step(10, 10, 3), 10);  // at its start
  EXPECT_EQ(dragsim::first_sampled_step(11, 10, 3), 13);  // between samples: the next
  EXPECT_EQ(dragsim::first_sampled_step(13, 10, 3), 13);  // on a sample
  EXPECT_EQ(dragsim::first_sampled_step(14, 10, 1), 14);
}

TEST(Fields, OneSampleMatchesAHandCalculationFromTheExportedState) {
  const fs::path root = fs::temp_directory_path() / ("dragsim_fields_" + std::to_string(getpid()));
  fs::remove_all(root);
  const fs::path run = root / "run";
  const std::string small = " --set box.lx=40 --set box.ly=30 --set tracer.diameter=6 --set tracer.force=1";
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
