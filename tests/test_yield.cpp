// `dragsim yield`: the bisection finds a known threshold. A single light body on a plate with
// Coulomb friction mu is held at rest exactly when F <= mu m g (MODEL.md's plate rule), and a
// sliding one under F < mu m g decelerates at (mu m g - F)/m until it stops: so F0 = mu m g.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "checkpoint/run_directory.hpp"
#include "tools/src/tracer_log.hpp"
#include "tools/src/yield_probe.hpp"

#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::output_of;
using dragsim_test::sh;
using dragsim_test::slurp;

namespace fs = std::filesystem;

namespace {

// The body: the tracer at D = 1 and m = 1 with two grains far away in a 60 x 60 box; mu = 0.5,
// g = 0.002, so F0 = mu m g = 1e-3. The source run pulls it at 2.5e-3 for 0.2 tau from rest:
// it slides at V0 = (2.5e-3 - 1e-3) * 0.2 = 3e-4. (Midpoints of [0, 2.5e-3] never hit 1e-3.)
constexpr double kF0 = 0.5 * 1.0 * 0.002;
const std::string kBody =
    " --set box.lx=60 --set box.ly=60 --set grains.count=2 --set tracer.diameter=1 --set tracer.mass=1"
    " --set plate.mu=0.5 --set tracer.force=2.5e-3 --set output.checkpoint_every=100";
// Probes of 40 tau classified on 5-tau windows; a body slower than 2e-5 d/tau is stuck (a held
// body has exactly 0). A probe at F0 - delta decelerates by delta/m per tau: with --decel 0.05
// (a 5% drop between windows) it is seen decelerating once delta * 5 tau > 5% of its speed, and
// it stops within the 160 tau of three extensions when delta > V0 / 160 = 1.9e-6. The tolerance
// 2e-5 is ten times that resolution, so the bracket must hold F0 itself.
const std::string kProbe = " --tolerance 2e-5 --probe-tau 40 --window-tau 5 --stuck-speed 2e-5 --decel 0.05";

class Yield : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = dragsim_test::fresh_dir("yield");
    ASSERT_EQ(sh(kBinary + " run " + DRAGSIM_SOURCE_DIR + "/scenarios/base.toml --out " + (root_ / "src" / "run").string() +
                 " --quiet --steps 100" + kBody),
              0);
    first_ = output_of(kBinary + " yield " + (root_ / "src").string() + kProbe + " --workers 2", &code_);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static nlohmann::json result() {
    std::ifstream in(root_ / "src" / "yield_probes" / "yield.json");
    return nlohmann::json::parse(in);
  }
  static fs::path root_;
  static std::string first_;
  static int code_;
};
fs::path Yield::root_;
std::string Yield::first_;
int Yield::code_ = -1;

}  // namespace

TEST_F(Yield, BisectionBracketsTheKnownPlateThreshold) {
  ASSERT_EQ(code_, 0) << first_;
  const nlohmann::json d = result().at("densities").at(0);
  const double stuck = d.at("bracket").at(0), flowing = d.at("bracket").at(1);
  EXPECT_LT(stuck, kF0);
  EXPECT_GE(flowing, kF0);
  EXPECT_LE(flowing - stuck, 2e-5);
  EXPECT_DOUBLE_EQ(d.at("F0_direct").get<double>(), 0.5 * (stuck + flowing));
  // Every verdict is the physics': below F0 stuck (held exactly at rest), above it flowing.
  int extended = 0;
  for (const auto& p : d.at("probes")) {
    const double f = p.at("force");
    EXPECT_EQ(p.at("class"), f < kF0 ? "stuck" : "flowing") << "F = " << f;
    // Held: exactly 0, except where the body stopped inside the window of an extended probe.
    if (f < kF0 && p.at("tau").get<double>() == 40.0) {
      EXPECT_EQ(p.at("window_speed").get<double>(), 0.0) << "F = " << f;
    }
    EXPECT_FALSE(p.at("undecided").get<bool>());
    if (p.at("tau").get<double>() > 40.0) ++extended;
    EXPECT_TRUE(fs::exists(fs::path(p.at("dir").get<std::string>()) / "summary.json"));  // an ordinary run
  }
  // ceil(log2(2.5e-3 / 2e-5)) = 7 probes; the one 3.9e-6 below F0 needed an extension to stop.
  EXPECT_EQ(d.at("probes").size(), 7u);
  EXPECT_EQ(extended, 1);
  EXPECT_NE(first_.find("F0 direct"), std::string::npos) << first_;
}

TEST_F(Yield, ASecondCallReusesTheProbesAndGivesTheSameResult) {
  ASSERT_EQ(code_, 0) << first_;
  const std::string before = slurp(root_ / "src" / "yield_probes" / "yield.json");
  int code = -1;
  const std::string again = output_of(kBinary + " yield " + (root_ / "src").string() + kProbe, &code);
  ASSERT_EQ(code, 0) << again;
  EXPECT_EQ(slurp(root_ / "src" / "yield_probes" / "yield.json"), before);
  // A probe stopped halfway, as a signal leaves it (its summary at the step it reached, the
  // later checkpoints not yet written), is resumed to its end, not taken as finished: the same result.
  const fs::path probe = result().at("densities").at(0).at("probes").at(2).at("dir").get<std::string>();
  const dragsim::RunRecord rec = dragsim::RunDirectory(probe).read_record();
  const long half = (rec.branched_at_step + rec.target_step) / 2;
  long removed = 0;
  for (const auto& [step, path] : dragsim::RunDirectory(probe).list_checkpoints())
    if (step > half) removed += fs::remove(path);
  EXPECT_GT(removed, 10);
  nlohmann::json summary = nlohmann::json::parse(slurp(probe / "summary.json"));
  summary["steps"] = half;
  std::ofstream(probe / "summary.json") << summary.dump();
  ASSERT_EQ(sh(kBinary + " yield " + (root_ / "src").string() + kProbe), 0);
  EXPECT_EQ(slurp(root_ / "src" / "yield_probes" / "yield.json"), before);
  EXPECT_EQ(nlohmann::json::parse(slurp(probe / "summary.json")).at("steps").get<long>(), rec.target_step);
}

TEST(YieldVerdict, ClassifiesAHandWrittenTracerLog) {
  const fs::path dir = dragsim_test::fresh_dir("yield_verdict");
  {
    dragsim::TracerLog log(dir / "tracer.csv", 1000);
    // Through the bed: v_x = -0.1 up to step 900, then -0.05 (the last window of 100 steps),
    // with the bed drifting at u_x = -0.02 throughout (which the verdict must take away).
    for (long step = 0; step <= 1000; step += 10)
      log.append({step, 0.0, 0.0, 0.0, step > 900 ? -0.07 : -0.12, 0.0, 0.0, 0.0, 0.0, -0.02, 0.0, 0.0});
  }
  const dragsim::ProbeVerdict v = dragsim::classify_probe(dir.string(), 100, 0.01, 0.2);
  EXPECT_DOUBLE_EQ(v.window_speed, 0.05);
  EXPECT_DOUBLE_EQ(v.previous_speed, 0.1);
  EXPECT_EQ(v.samples, 10);  // steps 910..1000
  EXPECT_FALSE(v.stuck);
  EXPECT_TRUE(v.decelerating);  // half the speed of the window before
  EXPECT_FALSE(dragsim::classify_probe(dir.string(), 100, 0.01, 0.6).decelerating);
  EXPECT_TRUE(dragsim::classify_probe(dir.string(), 100, 0.06, 0.2).stuck);
  fs::remove_all(dir);
}

// Options are checked before any source is read; neither needs the fixture's bisection.
TEST(YieldInput, BadOptionsAndSourcesAreNamed) {
  const fs::path root_ = dragsim_test::fresh_dir("yield_input");
  int code = -1;
  std::string out = output_of(kBinary + " yield " + (root_ / "src").string() + " --probe-tau 5 --window-tau 10", &code);
  EXPECT_EQ(code, 2);
  EXPECT_NE(out.find("--probe-tau > --window-tau"), std::string::npos) << out;
  out = output_of(kBinary + " yield " + (root_ / "src").string() + " --tolerance 0", &code);
  EXPECT_EQ(code, 2);
  EXPECT_NE(out.find("--tolerance must be > 0"), std::string::npos) << out;
  fs::create_directories(root_ / "empty");
  out = output_of(kBinary + " yield " + (root_ / "empty").string(), &code);
  EXPECT_EQ(code, 2);
  EXPECT_NE(out.find("no finished run"), std::string::npos) << out;
  out = output_of(kBinary + " yield " + (root_ / "missing").string(), &code);
  EXPECT_EQ(code, 2);
  EXPECT_NE(out.find("is not a folder of runs"), std::string::npos) << out;
  fs::remove_all(root_);
}
