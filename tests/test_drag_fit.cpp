// Drag-law fits on synthetic data with known parameters, cross-checked against scipy.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>

#include "engine/rng.hpp"
#include "replay/statistics.hpp"
#include "tools/src/drag_fit.hpp"
#include "tests/ci_scene.hpp"

namespace fs = std::filesystem;
using namespace dragsim;

namespace {
// The paper's critical law, with MODEL.md's reference values.
constexpr double kPhiC = 0.8437, kBeta = 0.277, kBetaPrime = 0.312, kCa = 2.0, kC0 = 0.05;
double alpha_of(double phi) { return kCa * std::pow(kPhiC - phi, -kBeta); }
double yield_of(double phi) { return kC0 * std::pow(kPhiC - phi, -kBetaPrime); }

// Runs at forces that put V across the fit window; V carries a 0.5% noise and that error.
std::vector<DragPoint> synthetic(double phi, Rng& rng, int seeds) {
  std::vector<DragPoint> p;
  for (double v : {0.10, 0.14, 0.18, 0.22, 0.26, 0.30})
    for (int s = 0; s < seeds; ++s) {
      const double force = yield_of(phi) + alpha_of(phi) * v * v;
      const double err = 0.005 * v;
      p.push_back({phi, force, v + err * (2.0 * rng.uniform() - 1.0), err});
    }
  return p;
}
}  // namespace

// One density: F0 and alpha come back from V(F) within 1% (the noise is 0.5% in V), and
// scipy's curve_fit on the same points, same model and weights, agrees to 1e-6.
TEST(DragFit, DensityFitRecoversF0AndAlphaAndAgreesWithScipy) {
  Rng rng(3);
  const std::vector<DragPoint> points = synthetic(0.82, rng, 3);
  const DensityFit fit = fit_density(points, 0.09, 0.31);
  ASSERT_TRUE(fit.ok);
  EXPECT_NEAR(fit.yield_force / yield_of(0.82), 1.0, 0.01);
  EXPECT_NEAR(fit.alpha / alpha_of(0.82), 1.0, 0.01);
  // The cross-check must run: a missing interpreter or scipy is a failure, not a skip
  // (tools/setup.sh installs python3-scipy).
  ASSERT_TRUE(fs::exists("/usr/bin/python3")) << "no /usr/bin/python3: cannot cross-check against scipy";
  const fs::path data = fs::temp_directory_path() / ("dragsim_fit_" + std::to_string(getpid()) + ".csv");
  {
    std::ofstream out(data);
    out.precision(17);
    for (const DragPoint& d : points) out << d.force << "," << d.speed << "," << d.speed_error << "\n";
  }
  // Each import on its own, so that the message names the one that failed.
  const std::string script =
      "import sys\n"
      "try:\n    import numpy as np\nexcept Exception as e:\n    sys.exit('import numpy failed: %s' % e)\n"
      "try:\n    from scipy.optimize import curve_fit\n"
      "except Exception as e:\n    sys.exit('from scipy.optimize import curve_fit failed: %s' % e)\n"
      "d = np.loadtxt(sys.argv[1], delimiter=',')\n"
      "f = lambda F, F0, a: np.sqrt(np.maximum(F - F0, 0) / a)\n"
      "p, _ = curve_fit(f, d[:,0], d[:,1], p0=[" + std::to_string(fit.yield_force * 0.9) + "," +
      std::to_string(fit.alpha * 1.1) + "], sigma=d[:,2], xtol=1e-14, ftol=1e-14, maxfev=100000)\n"
      "print('%.17g %.17g' % (p[0], p[1]))\n";
  const fs::path py = data.string() + ".py", err = data.string() + ".err";
  std::ofstream(py) << script;
  FILE* p = popen(("/usr/bin/python3 " + py.string() + " " + data.string() + " 2>" + err.string()).c_str(), "r");
  ASSERT_NE(p, nullptr) << "cannot start /usr/bin/python3";
  double f0 = NAN, alpha = NAN;
  const int got = std::fscanf(p, "%lf %lf", &f0, &alpha);
  const int status = pclose(p);
  std::ifstream err_in(err);
  const std::string errors{std::istreambuf_iterator<char>(err_in), std::istreambuf_iterator<char>()};
  fs::remove(data);
  fs::remove(py);
  fs::remove(err);
  const bool ran = WIFEXITED(status) && WEXITSTATUS(status) == 0 && got == 2;
  ASSERT_TRUE(ran) << "the scipy cross-check (/usr/bin/python3) did not run: " << errors;
  EXPECT_NEAR(fit.yield_force / f0, 1.0, 1e-6);
  EXPECT_NEAR(fit.alpha / alpha, 1.0, 1e-6);
}

// Five densities from 0.80 to 0.835 recover phi_c, beta and beta' (one shared phi_c), and
// fewer than five densities are refused rather than fitted.
TEST(DragFit, JointCriticalFitRecoversPhiCAndBothExponents) {
  Rng rng(4);
  std::vector<DensityFit> fits;
  for (double phi : {0.80, 0.81, 0.82, 0.83, 0.835}) fits.push_back(fit_density(synthetic(phi, rng, 3), 0.09, 0.31));
  const CriticalFit c = fit_critical(fits);
  ASSERT_TRUE(c.ok);
  EXPECT_NEAR(c.phi_c, kPhiC, 0.002);
  EXPECT_NEAR(c.beta, kBeta, 0.03);
  EXPECT_NEAR(c.beta_prime, kBetaPrime, 0.03);
  fits.pop_back();
  EXPECT_FALSE(fit_critical(fits).ok);
}

// `dragsim fit` over run directories (their summary.json) writes the tables with bootstrap
// error bars of the right size: the spread of each fitted parameter over 100 fresh draws of
// the injected noise (the true sampling error) against the bootstrap's, which resamples the
// 12 runs of each density. With 12 runs and 2 parameters per density a bootstrap error is about
// as good as an sd from 10 degrees of freedom, 1/sqrt(20) = 22% (plus 5% from 200 resamples
// and 7% from the 100 reference draws): a factor 3 either way, ln 3 = 1.1, is over 4 sigma.
TEST(DragFit, CommandReadsSummariesAndWritesErrorBars) {
  const std::vector<double> phis = {0.80, 0.81, 0.82, 0.83, 0.835};
  const fs::path root = fs::temp_directory_path() / ("dragsim_fitcmd_" + std::to_string(getpid()));
  fs::remove_all(root);
  Rng rng(5);
  std::vector<std::string> dirs;
  int n = 0;
  for (double phi : phis)
    for (const DragPoint& d : synthetic(phi, rng, 2)) {
      const fs::path dir = root / ("run" + std::to_string(n++));
      fs::create_directories(dir);
      nlohmann::json s;
      s["phi"] = d.phi;
      s["tracer"] = {{"F_ex", d.force}, {"V_mean", d.speed}, {"V_stderr", d.speed_error}};
      std::ofstream(dir / "summary.json") << s.dump();
      dirs.push_back(dir.string());
    }
  std::string cmd = std::string(DRAGSIM_BINARY) + " fit --v-low 0.09 --v-high 0.31 --out " + (root / "fit").string();
  for (const auto& d : dirs) cmd += " " + d;
  ASSERT_EQ(std::system((cmd + " >/dev/null 2>&1").c_str()), 0);
  std::ifstream in(root / "fit.json");
  const auto j = nlohmann::json::parse(in);
  fs::remove_all(root);
  EXPECT_NEAR(j.at("critical").at("phi_c").get<double>(), kPhiC, 0.003);
  ASSERT_EQ(j.at("densities").size(), phis.size());

  // The true sampling error: the same design, fresh noise.
  std::vector<std::vector<double>> f0(phis.size()), alpha(phis.size());
  std::vector<double> phi_c, beta, beta_prime;
  for (int r = 0; r < 100; ++r) {
    Rng draw(1000 + r);
    std::vector<DensityFit> fits;
    for (std::size_t k = 0; k < phis.size(); ++k) {
      fits.push_back(fit_density(synthetic(phis[k], draw, 2), 0.09, 0.31));
      ASSERT_TRUE(fits.back().ok) << "draw " << r << ", phi " << phis[k];
      f0[k].push_back(fits.back().yield_force);
      alpha[k].push_back(fits.back().alpha);
    }
    const CriticalFit c = fit_critical(fits);
    ASSERT_TRUE(c.ok) << "draw " << r;
    phi_c.push_back(c.phi_c);
    beta.push_back(c.beta);
    beta_prime.push_back(c.beta_prime);
  }
  auto check = [](const nlohmann::json& value, const std::vector<double>& draws, const std::string& what) {
    ASSERT_TRUE(value.is_number()) << what << " = " << value;
    const double bootstrap = value.get<double>(), truth = sample_standard_deviation(draws);
    EXPECT_GT(bootstrap, 0.0) << what;
    EXPECT_LT(std::fabs(std::log(bootstrap / truth)), std::log(3.0))
        << what << ": bootstrap " << bootstrap << ", spread over fresh noise " << truth;
  };
  for (std::size_t k = 0; k < phis.size(); ++k) {
    check(j.at("densities")[k].at("F0_err"), f0[k], "F0_err at phi " + std::to_string(phis[k]));
    check(j.at("densities")[k].at("alpha_err"), alpha[k], "alpha_err at phi " + std::to_string(phis[k]));
  }
  check(j.at("critical").at("phi_c_err"), phi_c, "phi_c_err");
  check(j.at("critical").at("beta_err"), beta, "beta_err");
  check(j.at("critical").at("beta_prime_err"), beta_prime, "beta_prime_err");
}

// Below the plate's Coulomb force (mu M g = 7.2e-5 for a D = 6 tracer at mu = 1e-3) the
// tracer never moves: the run is classified "stuck" and `fit` leaves it out; a pulled run
// is "flowing".
TEST(DragFit, StuckRunsAreClassifiedAndKeptOutOfTheFits) {
  const fs::path root = fs::temp_directory_path() / ("dragsim_stuck_" + std::to_string(getpid()));
  fs::remove_all(root);
  const std::string bin = DRAGSIM_BINARY, demo = std::string(DRAGSIM_SOURCE_DIR) + "/scenarios/demo.toml";
  const std::string small = " --quiet --steps 3000" + dragsim_test::ci_scene_sets() +
                            " --set plate.mu=1e-3 --set grains.mu_s=0";
  ASSERT_EQ(std::system((bin + " run " + demo + " --out " + (root / "stuck").string() + small +
                         " --set tracer.force=0.00005 >/dev/null 2>&1").c_str()), 0);
  ASSERT_EQ(std::system((bin + " run " + demo + " --out " + (root / "pulled").string() + small +
                         " --set tracer.force=0.5 >/dev/null 2>&1").c_str()), 0);
  auto motion = [&](const char* run) {
    std::ifstream in(root / run / "summary.json");
    return nlohmann::json::parse(in).at("tracer").at("motion").get<std::string>();
  };
  EXPECT_EQ(motion("stuck"), "stuck");
  EXPECT_EQ(motion("pulled"), "flowing");
  FILE* p = popen((bin + " fit " + (root / "stuck").string() + " " + (root / "pulled").string() + " --out " +
                   (root / "fit").string() + " 2>&1").c_str(), "r");
  std::string text;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) text += buf;
  pclose(p);
  EXPECT_NE(text.find("is stuck, left out"), std::string::npos) << text;
  fs::remove_all(root);
}

// Velocity-driven points lie exactly on F = F0 + alpha V^2 (V exact, F with its error): the
// weighted linear fit returns F0 and alpha to round-off; fewer than three points, or points
// at one speed only, give no fit; points outside the window are left out.
TEST(DragFit, VelocityDrivenPointsFitFDirectly) {
  std::vector<DragPoint> p;
  for (double v : {0.1, 0.15, 0.2, 0.25, 0.3, 0.5}) p.push_back({0.8, 0.02 + 3.0 * v * v, v, 0.0, 0.001 + v * 0.01});
  const DensityFit f = fit_density_velocity(p, 0.1, 0.3);
  EXPECT_TRUE(f.ok);
  EXPECT_EQ(f.points, 5);  // 0.5 is outside the window
  EXPECT_NEAR(f.yield_force, 0.02, 1e-13);
  EXPECT_NEAR(f.alpha, 3.0, 1e-12);
  EXPECT_FALSE(fit_density_velocity({p[0], p[1]}, 0.1, 0.3).ok);
  EXPECT_FALSE(fit_density_velocity({p[0], p[0], p[0]}, 0.1, 0.3).ok);
}
