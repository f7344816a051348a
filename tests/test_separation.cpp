// The separation-angle estimator (replay/separation.hpp) on synthetic profiles with a known
// theta0: the paper's form exactly, with an empty cavity, with noise (and whether the
// bootstrap error covers the truth), with a gradual wake; and the `surface_profile_command`
// that fits a profile CSV. Synthetic bins hold the model's average over the bin, as a bin of
// uniformly spread grains would.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>

#include "checkpoint/errors.hpp"
#include "engine/rng.hpp"
#include "engine/restitution.hpp"
#include "replay/separation.hpp"
#include "replay/surface_profile.hpp"
#include "tests/ci_scene.hpp"

using dragsim::fit_separation_angle;
using dragsim::fit_separation_angle_bootstrap;

namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr int kBins = 36;  // 5 degree bins over [0, 180]
constexpr double kWidth = M_PI / kBins;
const std::vector<double> kAngles = {60, 70, 80, 90, 100, 110};

struct Profile {
  std::vector<double> theta, u, count;
};

// The paper's form averaged over [lo, hi]: (1 / width) * integral of -A sin over the
// attached part.
double paper_mean(double lo, double hi, double t0, double amplitude) {
  if (t0 >= hi) return 0.0;
  return -amplitude * (std::cos(std::max(lo, t0)) - std::cos(hi)) / (hi - lo);
}

// A smooth profile's bin average by Simpson's rule (2000 panels: error far below 1e-9).
double smooth_mean(const std::function<double(double)>& f, double lo, double hi) {
  const int m = 2000;
  const double h = (hi - lo) / m;
  double s = f(lo) + f(hi);
  for (int k = 1; k < m; ++k) s += (k % 2 ? 4.0 : 2.0) * f(lo + k * h);
  return s * h / 3.0 / (hi - lo);
}

// Counts vary from bin to bin (and are lower in the wake) so that the weights matter.
// `cavity` leading bins are empty: count 0 and an undefined velocity.
Profile paper_profile(double t0_deg, double amplitude, int cavity, dragsim::Rng& rng) {
  Profile p;
  for (int k = 0; k < kBins; ++k) {
    const double lo = k * kWidth, hi = (k + 1) * kWidth;
    p.theta.push_back(lo + 0.5 * kWidth);
    const bool empty = k < cavity;
    p.count.push_back(empty ? 0.0 : (hi <= t0_deg * kDeg ? 20.0 : 60.0) + 60.0 * rng.uniform());
    p.u.push_back(empty ? NAN : paper_mean(lo, hi, t0_deg * kDeg, amplitude));
  }
  return p;
}

double normal(dragsim::Rng& rng) {  // Box-Muller
  const double u1 = 1.0 - rng.uniform(), u2 = rng.uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

// Noise of a bin mean of `count` grains: standard deviation 5% of A at the mean count, and
// proportional to 1 / sqrt(count), as the fit's weights assume.
void add_noise(Profile& p, double amplitude, dragsim::Rng& rng) {
  double mean_count = 0.0;
  for (double c : p.count) mean_count += c / p.count.size();
  for (std::size_t k = 0; k < p.u.size(); ++k)
    if (p.count[k] > 0.0) p.u[k] += 0.05 * amplitude * std::sqrt(mean_count / p.count[k]) * normal(rng);
}

}  // namespace

TEST(Separation, RecoversThePapersFormExactly) {
  dragsim::Rng rng(1);
  // Bin edges (60..110) and angles inside a bin, which the bin averages resolve too.
  std::vector<double> angles = kAngles;
  for (double t : {62.3, 87.9, 101.1, 113.75}) angles.push_back(t);
  for (double t0 : angles) {
    const Profile p = paper_profile(t0, 0.15, 0, rng);
    const auto fit = fit_separation_angle(p.theta, p.u, p.count);
    // Exact data: nothing but rounding separates the fit from the truth.
    EXPECT_NEAR(fit.theta0 / kDeg, t0, 1e-6) << t0;
    EXPECT_NEAR(fit.amplitude, 0.15, 1e-9) << t0;
    EXPECT_EQ(fit.theta0_lowest, fit.theta0) << "wake bins with grains pin theta0 down";
    EXPECT_EQ(fit.bins_used, kBins);
  }
}

// Data sampled at bin centres instead of averaged: at a bin-edge theta0 the bins are the
// averages of a profile with A larger by h / sin(h), so theta0 is the same.
TEST(Separation, CentreSampledPapersFormGivesTheSameAngle) {
  for (double t0 : kAngles) {
    Profile p;
    for (int k = 0; k < kBins; ++k) {
      const double th = (k + 0.5) * kWidth;
      p.theta.push_back(th);
      p.u.push_back(th >= t0 * kDeg ? -0.15 * std::sin(th) : 0.0);
      p.count.push_back(50.0);
    }
    const auto fit = fit_separation_angle(p.theta, p.u, p.count);
    const double h = 0.5 * kWidth;
    EXPECT_NEAR(fit.theta0 / kDeg, t0, 1e-6) << t0;  // exact data, rounding only
    EXPECT_NEAR(fit.amplitude, 0.15 * h / std::sin(h), 1e-9) << t0;
  }
}

// The first bins behind the tracer are empty (0 to 15 degrees), then a wake with grains at
// rest, then attached flow: the empty bins say nothing, the wake bins fix theta0.
TEST(Separation, AnEmptyCavityBelowTheWakeChangesNothing) {
  dragsim::Rng rng(2);
  for (double t0 : kAngles) {
    const Profile p = paper_profile(t0, 0.12, 3, rng);
    const auto fit = fit_separation_angle(p.theta, p.u, p.count);
    EXPECT_NEAR(fit.theta0 / kDeg, t0, 1e-6) << t0;  // exact data, rounding only
    EXPECT_NEAR(fit.amplitude, 0.12, 1e-9) << t0;
    EXPECT_EQ(fit.theta0_lowest, fit.theta0);
    EXPECT_EQ(fit.bins_used, kBins - 3);
  }
}

// The cavity reaches up to theta0 and there is no wake data: every theta0 inside the cavity
// fits equally. The fit takes the cavity's upper edge (the flow is attached from the first
// bin with grains) and says that anything down to 0 fits as well.
TEST(Separation, AnEmptyCavityWithNoWakePutsTheAngleAtItsEdge) {
  dragsim::Rng rng(3);
  for (double t0 : kAngles) {
    const int cavity = static_cast<int>(std::lround(t0 / 5.0));
    const Profile p = paper_profile(t0, 0.15, cavity, rng);
    const auto fit = fit_separation_angle_bootstrap(p.theta, p.u, p.count);
    EXPECT_NEAR(fit.theta0 / kDeg, t0, 1e-9) << t0;  // the edge itself, up to rounding
    EXPECT_EQ(fit.theta0_lowest, 0.0) << t0;
    EXPECT_NEAR(fit.amplitude, 0.15, 1e-9) << t0;
    EXPECT_LT(fit.theta0_stderr, 1e-9) << "exact data: only rounding to resample";
  }
}

// Grains at rest right behind the tracer (0 to 15 degrees), then empty bins up to theta0:
// the residual is flat from 15 degrees to the first attached bin, and the fit says so.
TEST(Separation, AnEmptyGapInTheWakeGivesTheIntervalThatFitsEqually) {
  dragsim::Rng rng(10);
  for (double t0 : kAngles) {
    Profile p = paper_profile(t0, 0.15, 0, rng);
    for (int k = 3; k < std::lround(t0 / 5.0); ++k) p.count[k] = 0.0, p.u[k] = NAN;
    const auto fit = fit_separation_angle(p.theta, p.u, p.count);
    EXPECT_NEAR(fit.theta0 / kDeg, t0, 1e-9) << t0;  // the gap's upper edge, up to rounding
    EXPECT_NEAR(fit.theta0_lowest / kDeg, 15.0, 1e-9) << t0;
  }
}

TEST(Separation, AttachedFlowEverywhereSeparatesAtTheRearAxis) {
  dragsim::Rng rng(4);
  const Profile p = paper_profile(0.0, 0.1, 0, rng);
  const auto fit = fit_separation_angle(p.theta, p.u, p.count);
  EXPECT_NEAR(fit.theta0, 0.0, 1e-9);  // the first bin is fully attached: theta0 at its lower edge, 0
  EXPECT_NEAR(fit.amplitude, 0.1, 1e-9);
}

// 5% noise (of A, per bin mean); no cavity, a cavity below the wake, or a cavity up to
// theta0 (no wake data): theta0 within 1 degree, a non-zero bootstrap error, and the truth
// inside 2 bootstrap errors for at least 90% of the profiles (a sound error bar gives ~95%).
TEST(Separation, NoisyProfilesAndTheBootstrapErrorCoversTheTruth) {
  dragsim::Rng rng(5);
  int profiles = 0, covered = 0;
  double worst = 0.0, sum_err = 0.0;
  for (double t0 : kAngles)
    for (int rep = 0; rep < 20; ++rep) {
      const int cavity[3] = {0, 3, static_cast<int>(std::lround(t0 / 5.0))};
      Profile p = paper_profile(t0, 0.15, cavity[rep % 3], rng);
      add_noise(p, 0.15, rng);
      const auto fit = fit_separation_angle_bootstrap(p.theta, p.u, p.count, 200, 100 + rep);
      const double miss = std::fabs(fit.theta0 / kDeg - t0), err = fit.theta0_stderr / kDeg;
      // At 5% noise the partly attached bin at theta0 is read to ~5% of a 5 degree bin.
      EXPECT_LT(miss, 1.0) << t0 << " rep " << rep;
      EXPECT_GT(err, 0.0);
      EXPECT_LT(err, 1.0) << "an error bar this wide would cover anything";
      EXPECT_NEAR(fit.amplitude, 0.15, 0.05 * 0.15);  // 36 bins at 5% noise each: ~1% on A
      ++profiles;
      covered += miss <= 2.0 * err;
      worst = std::max(worst, miss);
      sum_err += err;
    }
  EXPECT_GE(covered, 0.9 * profiles) << covered << " of " << profiles;
  std::printf("noisy: %d of %d within 2 sigma, worst miss %.3f deg, mean error %.3f deg\n", covered, profiles, worst,
              sum_err / profiles);
}

// Multiplicative noise (5% of the local u) leaves the wake exact; recovery stays within 1 degree.
TEST(Separation, MultiplicativeNoise) {
  dragsim::Rng rng(6);
  for (double t0 : kAngles)
    for (int rep = 0; rep < 5; ++rep) {
      Profile p = paper_profile(t0, 0.15, 0, rng);
      for (double& v : p.u) v *= 1.0 + 0.05 * normal(rng);
      const auto fit = fit_separation_angle(p.theta, p.u, p.count);
      EXPECT_NEAR(fit.theta0 / kDeg, t0, 1.0) << t0;  // as for additive noise: ~5% of a bin
    }
}

// A gradual wake: the flow recovers from 0 to -A sin(theta) over `ramp` degrees below the
// angle t1 (smoothstep or linear). A step fitted by least squares sits where its jump is
// split evenly by the data (d residual / d theta0 = u^2 - (u + A sin)^2 = 0), i.e. where the
// flow has recovered half the fitted attached speed A sin(theta): near t1 - ramp / 2 for
// these symmetric ramps (the sin factor and A, fitted a little low, move it by up to 0.7
// degree). That is what theta0 should be. With bins a few times narrower than the ramp the fit finds it;
// with 5 degree bins a ramp over 2 to 4 bins leaves two near-equal minima, the step inside
// the bin just below or just above the half-recovery point (for a linear ramp over bins
// 1/8, 3/8, 5/8, 7/8 recovered: x = 3/8 or 5/8 attached, equal residuals), so no step fit
// can do better than about half a bin there. This is a resolution limit, not noise: the
// bootstrap error of such a profile (0.1 to 0.5 degree) does not cover it. Counts vary
// smoothly here; counts scattered bin to bin inside the ramp move the balance by up to
// about 1 degree more, since the weights decide where the misfit balances.
TEST(Separation, AGradualWakeSeparatesWhereTheFlowIsHalfRecovered) {
  double worst[2] = {0.0, 0.0};
  for (int bins : {36, 180})
    for (double t1 : kAngles)
      for (double ramp : {10.0, 15.0, 20.0})
        for (bool smooth : {true, false}) {
          const double a = (t1 - ramp) * kDeg, b = t1 * kDeg, width = M_PI / bins;
          const auto f = [&](double th) {
            const double s = std::clamp((th - a) / (b - a), 0.0, 1.0);
            return -0.15 * std::sin(th) * (smooth ? s * s * (3.0 - 2.0 * s) : s);
          };
          Profile p;
          for (int k = 0; k < bins; ++k) {
            p.theta.push_back((k + 0.5) * width);
            p.u.push_back(smooth_mean(f, k * width, (k + 1) * width));
            p.count.push_back(30.0 + 25.0 * (1.0 - std::cos(p.theta.back())));  // denser at the front
          }
          const auto fit = fit_separation_angle(p.theta, p.u, p.count);
          // Where the flow is half the fitted attached flow (bisection on the ramp).
          double lo = a, hi = b;
          for (int it = 0; it < 60; ++it) {
            const double mid = 0.5 * (lo + hi);
            (f(mid) > -0.5 * fit.amplitude * std::sin(mid) ? lo : hi) = mid;
          }
          const double miss = std::fabs(fit.theta0 - lo) / kDeg;
          worst[bins == 180] = std::max(worst[bins == 180], miss);
          // 1 degree bins: within 1 degree; 5 degree bins: within half a bin (see above).
          EXPECT_LT(miss, bins == 180 ? 1.0 : 2.5) << bins << " bins, t1 " << t1 << " ramp " << ramp
                                                   << (smooth ? " smoothstep" : " linear");
        }
  std::printf("gradual wake: worst miss %.2f deg with 5 degree bins, %.2f with 1 degree bins\n", worst[0], worst[1]);
}

TEST(Separation, RefusesMismatchedOrUnorderedBins) {
  EXPECT_THROW(fit_separation_angle({0.1, 0.2}, {0.0}, {1.0, 1.0}), std::invalid_argument);
  EXPECT_THROW(fit_separation_angle({0.2, 0.1}, {0.0, 0.0}, {1.0, 1.0}), std::invalid_argument);
}

namespace {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("dragsim_sep_" + std::to_string(::testing::UnitTest::GetInstance()
                                                                                   ->random_seed()) +
                                               "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
  TempDir() {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

void write_text(const fs::path& path, const std::string& text) { std::ofstream(path) << text; }

// A `dragsim surface`-like CSV, columns in another order and extra ones, "nan" in empty bins.
std::string profile_csv(const Profile& p) {
  std::ostringstream s;
  s.precision(12);
  s << "count,u_r,theta_deg,pressure,u_theta\n";
  for (std::size_t k = 0; k < p.theta.size(); ++k)
    s << p.count[k] << ",0.0," << p.theta[k] / kDeg << ",1.5," << (p.count[k] > 0 ? p.u[k] : NAN) << "\n";
  return s.str();
}

}  // namespace

TEST(SurfaceProfile, FitsACsvAndWritesTheJson) {
  TempDir dir;
  dragsim::Rng rng(8);
  Profile p = paper_profile(75.0, 0.2, 3, rng);
  add_noise(p, 0.2, rng);
  const fs::path csv = dir.path / "prof.csv";
  write_text(csv, profile_csv(p));
  ASSERT_EQ(dragsim::surface_profile_command(csv.string(), ""), 0);
  const fs::path json = dir.path / "prof_separation.json";  // the default stem
  ASSERT_TRUE(fs::exists(json));
  const auto j = nlohmann::json::parse(std::ifstream(json));
  EXPECT_NEAR(j.at("theta0_deg").get<double>(), 75.0, 1.0);  // 5% noise: as in the noisy test
  EXPECT_GT(j.at("theta0_stderr_deg").get<double>(), 0.0);
  EXPECT_NEAR(j.at("amplitude").get<double>(), 0.2, 0.01);
  EXPECT_EQ(j.at("bins_used").get<int>(), kBins - 3);
  EXPECT_EQ(j.at("source").get<std::string>(), csv.string());
  EXPECT_TRUE(j.at("method").is_string());

  ASSERT_EQ(dragsim::surface_profile_command(csv.string(), (dir.path / "sub" / "fit").string()), 0);
  EXPECT_TRUE(fs::exists(dir.path / "sub" / "fit.json"));  // an explicit stem, folder made
}

TEST(SurfaceProfile, RefusesBadInputNamingTheProblem) {
  TempDir dir;
  dragsim::Rng rng(9);
  const std::string good = profile_csv(paper_profile(80.0, 0.2, 0, rng));
  const auto expect_refused = [&](const std::string& name, const std::string& text, const std::string& what) {
    const fs::path path = dir.path / name;
    if (!text.empty()) write_text(path, text);
    try {
      dragsim::surface_profile_command(path.string(), "");
      ADD_FAILURE() << name << " was accepted";
    } catch (const dragsim::InputError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(path.string()), std::string::npos) << msg;
      EXPECT_NE(msg.find(what), std::string::npos) << msg;
    }
  };
  // Change the first data row (line 2) of the good file.
  const auto with_row = [&](const std::string& row) {
    const auto a = good.find('\n') + 1, b = good.find('\n', a);
    return good.substr(0, a) + row + good.substr(b);
  };
  expect_refused("missing.csv", "", "cannot open");
  expect_refused("nocolumn.csv", "theta_deg,count,u_r\n2.5,10,0\n", ":1: the header has no column u_theta");
  expect_refused("text.csv", with_row("10,0,2.5,1,fast"), ":2: u_theta is not a number: 'fast'");
  expect_refused("partly.csv", with_row("10,0,2.5x,1,0"), ":2: theta_deg is not a number");
  expect_refused("range.csv", with_row("10,0,-2.5,1,0"), ":2: theta_deg -2.5 is outside [0, 180]");
  expect_refused("order.csv", with_row("10,0,50,1,0"), ":3: theta_deg");
  expect_refused("negative.csv", with_row("-1,0,2.5,1,0"), ":2: count -1 is negative");
  expect_refused("short.csv", with_row("10,0,2.5"), ":2: 3 cells, the header has 5");
  expect_refused("few.csv", "theta_deg,count,u_theta\n10,5,0\n30,5,-0.1\n50,0,nan\n70,5,-0.2\n",
                 "only 3 bins with grains");
}

// `dragsim surface` on a short run of two seeds: one row per bin, a fitted theta0 with a
// bootstrap error over the seeds, and undefined (not zero) velocities in empty bins. Needs
// the built binary (the CMake test target defines DRAGSIM_BINARY).
#ifdef DRAGSIM_BINARY
#include <unistd.h>

TEST(Separation, SurfaceCommandWritesProfilesAndAFit) {
  const fs::path root = fs::temp_directory_path() / ("dragsim_surface_" + std::to_string(getpid()));
  fs::remove_all(root);
  const std::string bin = DRAGSIM_BINARY, demo = std::string(DRAGSIM_SOURCE_DIR) + "/scenarios/demo.toml";
  for (int seed : {1, 2}) {
    const std::string cmd = bin + " run " + demo + " --out " + (root / ("s" + std::to_string(seed))).string() +
                            " --quiet --steps 4000" + dragsim_test::ci_scene_sets() +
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
  EXPECT_TRUE(j.at("theta0_stderr_deg").is_number());
  // The perfect fluid has no free parameter: p_inf = (1 + e) rho V^2 with rho = 4 phi / pi, V
  // the mean tracer speed and e the number-weighted grain-tracer restitution, here the mean of
  // small-tracer and large-tracer (half the grains each) at k_n = 1, eta_n = 0.75, masses d^2.
  const auto& pf = j.at("perfect_fluid_pressure");
  const double m_t = 36.0, e = 0.5 * (dragsim::restitution_coefficient(1.0, 0.75, dragsim::reduced_mass(1.0, m_t)) +
                                      dragsim::restitution_coefficient(1.0, 0.75, dragsim::reduced_mass(1.96, m_t)));
  EXPECT_NEAR(pf.at("e").get<double>(), e, 1e-12);  // the same closed form, summed over grains
  const double V = j.at("tracer_speed_mean").get<double>(), rho = pf.at("rho").get<double>();
  EXPECT_NEAR(rho, 4.0 * pf.at("phi").get<double>() / M_PI, 1e-15);
  EXPECT_NEAR(pf.at("p_inf").get<double>(), (1.0 + e) * rho * V * V, 1e-12 * rho * V * V);
  EXPECT_NEAR(pf.at("p_inf_paper_e").get<double>(), 1.92 * rho * V * V, 1e-12 * rho * V * V);
  std::ifstream csv(root / "surf.csv");
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "theta_deg,count,u_r,u_theta,pressure,potential_u_theta,potential_dp,potential_p,potential_p_paper_e");
  int rows = 0;
  double drag = 0.0;
  std::vector<double> theta, count, ut;
  while (std::getline(csv, line)) {
    ++rows;
    std::vector<std::string> cell;
    std::stringstream cells(line);
    for (std::string c; std::getline(cells, c, ',');) cell.push_back(c);
    ASSERT_EQ(cell.size(), 9u) << line;
    if (std::stod(cell[1]) == 0.0) {
      EXPECT_EQ(cell[2], "nan") << "an empty bin has no velocity: " << line;
      EXPECT_EQ(cell[3], "nan") << line;
    }
    const double th = std::stod(cell[0]) * M_PI / 180.0, s = std::sin(th);
    // The curves: dp = (rho/2) V^2 (1 - 4 sin^2), p = p_inf + dp (10 significant digits).
    EXPECT_NEAR(std::stod(cell[6]), 0.5 * rho * V * V * (1.0 - 4.0 * s * s), 1e-9 * rho * V * V) << line;
    EXPECT_NEAR(std::stod(cell[7]), pf.at("p_inf").get<double>() + std::stod(cell[6]), 1e-9 * rho * V * V) << line;
    drag -= 2.0 * 3.0 * (M_PI / 18.0) * std::stod(cell[4]) * std::cos(th);  // -a \oint p cos, a = 3
    theta.push_back(th);
    count.push_back(std::stod(cell[1]));
    ut.push_back(cell[3] == "nan" ? NAN : std::stod(cell[3]));
  }
  EXPECT_EQ(rows, 18);
  // The drag integrated from p(theta), recomputed from the CSV (10 digits), and the measured
  // contact force on the tracer: along +x, against the pull.
  EXPECT_NEAR(j.at("drag").at("from_normal_pressure").get<double>(), drag, 1e-8 * std::fabs(drag) + 1e-12);
  EXPECT_GT(j.at("drag").at("measured_contact_force").get<double>(), 0.0);
  // theta0 is the estimator's on the command's own profile (CSV: 10 digits, so 1e-6 rad).
  EXPECT_NEAR(j.at("theta0_deg").get<double>() * M_PI / 180.0, dragsim::fit_separation_angle(theta, ut, count).theta0,
              1e-6);
  // The command's CSV is what surface_profile_command reads.
  ASSERT_EQ(dragsim::surface_profile_command((root / "surf.csv").string(), (root / "again").string()), 0);
  fs::remove_all(root);
}
#endif
