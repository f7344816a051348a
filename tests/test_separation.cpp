// The separation-angle estimator on synthetic data with a known theta0 (MODEL.md): the
// attached potential flow -A sin(theta), a linear wake, noise, and empty cavity bins.
#include <gtest/gtest.h>

#include <cmath>

#include "engine/rng.hpp"
#include "tools/src/separation.hpp"

using dragsim::fit_separation_angle;

TEST(Separation, RecoversAKnownAngleFromNoisySyntheticProfiles) {
  dragsim::Rng rng(5);
  for (double theta0_deg : {70.0, 80.0, 95.0}) {
    const double t0 = theta0_deg * M_PI / 180.0, amplitude = 0.18;
    std::vector<double> theta, u, w;
    for (int k = 0; k < 36; ++k) {
      const double th = (k + 0.5) * M_PI / 36.0;
      const double clean = th >= t0 ? -amplitude * std::sin(th) : -amplitude * std::sin(t0) * th / t0;
      theta.push_back(th);
      // Noise of 2% of the amplitude; the cavity (first 3 bins) is empty: NaN and weight 0.
      u.push_back(k < 3 ? NAN : clean + 0.02 * amplitude * (2.0 * rng.uniform() - 1.0));
      w.push_back(k < 3 ? 0.0 : 50.0 + 10.0 * rng.uniform());
    }
    const auto fit = fit_separation_angle(theta, u, w);
    // Bins are 5 degrees wide; with 2% noise the angle comes back within 2 degrees.
    EXPECT_NEAR(fit.theta0 * 180.0 / M_PI, theta0_deg, 2.0);
    EXPECT_NEAR(fit.amplitude, amplitude, 0.02 * amplitude);
  }
}

// Behind a fast tracer the rear is an empty cavity: no bin below its edge has grains. The
// flow is attached from the first bin with grains on, so theta0 is the cavity's edge, not
// an arbitrary angle inside it where no data can tell.
TEST(Separation, AnEmptyCavityPutsTheAngleAtItsEdge) {
  std::vector<double> theta, u, w;
  for (int k = 0; k < 36; ++k) {
    const double th = (k + 0.5) * M_PI / 36.0;
    theta.push_back(th);
    const bool cavity = k < 15;  // 0 to 75 degrees
    u.push_back(cavity ? NAN : -0.15 * std::sin(th));
    w.push_back(cavity ? 0.0 : 100.0);
  }
  const auto fit = fit_separation_angle(theta, u, w);
  EXPECT_NEAR(fit.theta0 * 180.0 / M_PI, 75.0, 0.05);
  EXPECT_NEAR(fit.amplitude, 0.15, 1e-9);
}

TEST(Separation, PurePotentialFlowSeparatesAtTheRearAxis) {
  // Flow attached everywhere: the fitted wake shrinks to the first bin.
  std::vector<double> theta, u, w;
  for (int k = 0; k < 36; ++k) {
    const double th = (k + 0.5) * M_PI / 36.0;
    theta.push_back(th);
    u.push_back(-0.1 * std::sin(th));
    w.push_back(1.0);
  }
  const auto fit = fit_separation_angle(theta, u, w);
  EXPECT_LT(fit.theta0 * 180.0 / M_PI, 2.5 + 0.1);
  EXPECT_NEAR(fit.amplitude, 0.1, 1e-6);
}

#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

// `dragsim surface` on a short run of two seeds: one row per bin, a fitted theta0 with a
// bootstrap error over the seeds, and undefined (not zero) velocities in empty bins.
TEST(Separation, SurfaceCommandWritesProfilesAndAFit) {
  namespace fs = std::filesystem;
  const fs::path root = fs::temp_directory_path() / ("dragsim_surface_" + std::to_string(getpid()));
  fs::remove_all(root);
  const std::string bin = DRAGSIM_BINARY, demo = std::string(DRAGSIM_SOURCE_DIR) + "/scenarios/demo.toml";
  for (int seed : {1, 2}) {
    const std::string cmd = bin + " run " + demo + " --out " + (root / ("s" + std::to_string(seed))).string() +
                            " --quiet --steps 4000 --set box.lx=40 --set box.ly=30 --set tracer.diameter=6"
                            " --set tracer.force=1 --set output.checkpoint_every=1000 --set run.seed=" +
                            std::to_string(seed) + " >/dev/null 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0);
  }
  const std::string cmd = bin + " surface " + (root / "s1").string() + " " + (root / "s2").string() +
                          " --from 2000 --to 4000 --every 50 --bins 18 --out " + (root / "surf").string() +
                          " >/dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  std::ifstream js(root / "surf.json");
  const auto j = nlohmann::json::parse(js);
  EXPECT_GT(j.at("theta0_deg").get<double>(), 0.0);
  EXPECT_LT(j.at("theta0_deg").get<double>(), 180.0);
  EXPECT_TRUE(j.at("theta0_stderr_deg").is_number());
  std::ifstream csv(root / "surf.csv");
  std::string line;
  int rows = -1;
  while (std::getline(csv, line)) {
    ++rows;
    if (rows == 0) continue;
    std::stringstream cells(line);
    std::string theta, count, ur, ut;
    std::getline(cells, theta, ',');
    std::getline(cells, count, ',');
    std::getline(cells, ur, ',');
    std::getline(cells, ut, ',');
    if (std::stod(count) == 0.0) {
      EXPECT_EQ(ur, "nan") << "an empty bin has no velocity: " << line;
      EXPECT_EQ(ut, "nan") << line;
    }
  }
  EXPECT_EQ(rows, 18);
  fs::remove_all(root);
}
