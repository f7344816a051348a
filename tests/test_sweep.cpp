// Sweeps: one manifest, a worker pool, resumable, and a results table that does not depend
// on the number of workers or on interruptions.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "tests/ci_scene.hpp"
#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::kDemo;
using dragsim_test::output_of;
using dragsim_test::slurp;
using dragsim_test::sh;

namespace fs = std::filesystem;

namespace {

// An empty scratch directory for one test's sweeps.
fs::path fresh_root(const std::string& tag) { return dragsim_test::fresh_dir("sweep_" + tag); }

// A manifest `name` in `root` over the demo scene in the small CI box (40 x 30, D = 6),
// writing to `out`: `grid` holds the axes (phi, force, seed, friction lines), `set` any
// overrides after the box's. Returns its path.
std::string write_manifest(const fs::path& root, const std::string& name, const std::string& out,
                           const std::string& grid, long steps, const std::string& set = "") {
  std::ofstream(root / name) << "[sweep]\nscenario = \"" << kDemo << "\"\nout = \"" << out << "\"\n"
                             << grid << "steps = " << steps
                             << "\nset = [\"box.lx=40\", \"box.ly=30\", \"tracer.diameter=6\"" << set << "]\n";
  return (root / name).string();
}

}  // namespace

TEST(Sweep, TableIsIndependentOfWorkersAndInterruptions) {
  const fs::path root = fresh_root("");
  auto manifest = [&](const std::string& name, const std::string& out) {
    return write_manifest(root, name, out, "phi = [0.74, 0.76]\nforce = [0.5, 1.0]\nseed = [1, 2]\nfriction = [0.0, 0.2]\n", 1500);
  };
  const std::string bin = kBinary;
  const std::string one = manifest("one.toml", "one"), two = manifest("two.toml", "two");
  ASSERT_EQ(sh(bin + " sweep " + one + " --workers 1"), 0);
  ASSERT_EQ(sh(bin + " sweep " + two + " --workers 3"), 0);
  const std::string table = slurp(root / "one/results.csv");
  std::string other = slurp(root / "two/results.csv");
  EXPECT_EQ(std::count(table.begin(), table.end(), '\n'), 17);  // header + 2 x 2 x 2 x 2 points
  EXPECT_EQ(table, other) << "the table must not depend on the worker count";
  // Interrupted sweep: a finished point lost its summary, another its whole directory.
  fs::remove(root / "two/phi0.76_F1_mu0.2_seed2/summary.json");
  fs::remove(root / "two/phi0.76_F1_mu0.2_seed2/checkpoints/step_000000001500.h5");
  fs::remove_all(root / "two/phi0.74_F0.5_mu0_seed1");
  ASSERT_EQ(sh(bin + " sweep " + two + " --workers 2"), 0);
  EXPECT_EQ(slurp(root / "two/results.csv"), table) << "a resumed sweep must give the same table";
  // Bad manifests are refused (exit 2) with the file and the key named.
  const std::pair<std::string, std::string> bad[] = {
      {"phi = [0.7]\nforce = [0.5]\nseed = [1]\nsteps = 10\nspeed = 3\n", "unknown key sweep.speed"},
      {"phi = [0.7]\nforce = []\nseed = [1]\nsteps = 10\n", "force is empty"},
      {"phi = [\"a\"]\nforce = [0.5]\nseed = [1]\nsteps = 10\n", "phi must hold numbers"},
      {"force = [0.5]\nseed = [1]\nsteps = 10\n", "[sweep] needs a list phi"},
      {"phi = [0.7]\nforce = [0.5]\nseed = [1]\nsteps = -3\n", "steps must be at least 1"}};
  for (const auto& [body, message] : bad) {
    const fs::path path = root / "bad.toml";
    std::ofstream(path) << "[sweep]\nscenario = \"" << kDemo << "\"\nout = \"x\"\n" << body;
    int code = 0;
    const std::string out = output_of(bin + " sweep " + path.string(), &code);
    EXPECT_EQ(code, 2) << out;
    EXPECT_NE(out.find(path.string() + ": " + message), std::string::npos) << out;
  }
  fs::remove_all(root);
}

// A finished sweep asked for more steps extends each point from its last checkpoint; the
// table (V, errors, digests) is then the table of a sweep run that long from the start.
TEST(Sweep, MoreStepsExtendFinishedPointsBitwise) {
  const fs::path root = fresh_root("extend_");
  auto manifest = [&](const std::string& name, const std::string& out, int steps) {
    return write_manifest(root, name, out, "phi = [0.76]\nforce = [0.5, 1.0]\nseed = [1]\nfriction = [0.2]\n", steps,
                          ", \"output.checkpoint_every=500\"");
  };
  const std::string bin = kBinary;
  ASSERT_EQ(sh(bin + " sweep " + manifest("long.toml", "long", 2000) + " --workers 2"), 0);
  ASSERT_EQ(sh(bin + " sweep " + manifest("grow.toml", "grow", 1000) + " --workers 2"), 0);
  const std::string short_table = slurp(root / "grow/results.csv");
  EXPECT_NE(short_table.find(",1000,"), std::string::npos);
  // Collected before they are extended, the 1000-step points are not results of a 2000-step
  // sweep (as a run stopped by a signal, whose summary is at the step it reached, is not).
  int code = 0;
  const std::string collected = output_of(bin + " collect " + manifest("grow.toml", "grow", 2000), &code);
  EXPECT_EQ(code, 1) << collected;
  EXPECT_NE(collected.find("2 missing (2 stopped before their last step)"), std::string::npos) << collected;
  const std::string header_only = slurp(root / "grow/results.csv");
  EXPECT_EQ(std::count(header_only.begin(), header_only.end(), '\n'), 1);
  ASSERT_EQ(sh(bin + " sweep " + manifest("grow.toml", "grow", 2000) + " --workers 2"), 0);
  const std::string longer = slurp(root / "grow/results.csv");
  std::string direct = slurp(root / "long/results.csv");
  // The tables name their own directories only by the point name, so they compare as bytes.
  EXPECT_EQ(longer, direct) << "extending to 2000 steps must equal running 2000 steps";
  EXPECT_EQ(slurp(root / "grow/phi0.76_F0.5_mu0.2_seed1/tracer.csv"), slurp(root / "long/phi0.76_F0.5_mu0.2_seed1/tracer.csv"));
  fs::remove_all(root);
}

// Slurm array tasks (`--task point:K`) take the same decision a local sweep takes for each
// point: a finished point is left alone, one the manifest now wants longer is extended, and
// one stopped part-way (preempted: no summary, its last checkpoints lost) is resumed, not
// branched again. Each ends with the table of a local sweep run that long at once.
TEST(Sweep, ArrayTasksExtendAndResumeLikeTheLocalSweep) {
  const fs::path root = fresh_root("task_");
  auto manifest = [&](const std::string& name, const std::string& out, int steps) {
    return write_manifest(root, name, out, "phi = [0.76]\nforce = [0.5]\nseed = [1]\n", steps,
                          ", \"output.checkpoint_every=500\"");
  };
  const std::string bin = kBinary;
  ASSERT_EQ(sh(bin + " sweep " + manifest("local.toml", "local", 2000) + " --workers 1"), 0);
  const std::string short_manifest = manifest("tasks.toml", "tasks", 1000);
  ASSERT_EQ(sh(bin + " sweep " + short_manifest + " --task packing:0"), 0);
  ASSERT_EQ(sh(bin + " sweep " + short_manifest + " --task point:0"), 0);
  const fs::path point = root / "tasks/phi0.76_F0.5_seed1";
  const std::string at_1000 = slurp(point / "summary.json");
  ASSERT_EQ(sh(bin + " sweep " + short_manifest + " --task point:0"), 0);
  EXPECT_EQ(slurp(point / "summary.json"), at_1000) << "a finished point must be left as it is";
  const std::string long_manifest = manifest("tasks.toml", "tasks", 2000);
  ASSERT_EQ(sh(bin + " sweep " + long_manifest + " --task point:0"), 0);
  ASSERT_EQ(sh(bin + " collect " + long_manifest), 0);
  const std::string local_table = slurp(root / "local/results.csv");
  EXPECT_EQ(slurp(root / "tasks/results.csv"), local_table) << "an extended task must equal the longer run";
  // Preempted: no summary and the last two checkpoints gone; the task resumes from step 1000.
  fs::remove(point / "summary.json");
  fs::remove(point / "checkpoints/step_000000002000.h5");
  fs::remove(point / "checkpoints/step_000000001500.h5");
  std::ofstream(point / "kept_by_resume") << "a branch (--force) would remove this file\n";
  ASSERT_EQ(sh(bin + " sweep " + long_manifest + " --task point:0"), 0);
  EXPECT_TRUE(fs::exists(point / "kept_by_resume")) << "the preempted point must be resumed, not branched again";
  ASSERT_EQ(sh(bin + " collect " + long_manifest), 0);
  EXPECT_EQ(slurp(root / "tasks/results.csv"), local_table) << "a resumed task must equal the unbroken run";
  EXPECT_EQ(slurp(point / "tracer.csv"), slurp(root / "local/phi0.76_F0.5_seed1/tracer.csv"));
  fs::remove_all(root);
}

// A velocity sweep: the manifest varies tracer.velocity instead of tracer.force; three points
// run through sweep, collect (the same table) and fit, which fits F(V) directly (F the noisy
// variable): three speeds in the default window give alpha > 0 and a finite F0. A manifest
// with both axes is refused, and so is a fit that mixes the drives.
TEST(Sweep, VelocitySweepRunsCollectsAndFits) {
  const fs::path root = fresh_root("velocity_");
  const std::string path =
      write_manifest(root, "v.toml", "v_out", "phi = [0.76]\nvelocity = [0.1, 0.2, 0.3]\nseed = [1]\n", 2000);
  int code = 0;
  std::string out = output_of(kBinary + " sweep " + path + " --workers 2", &code);
  ASSERT_EQ(code, 0) << out;
  const std::string table = slurp(root / "v_out/results.csv");
  EXPECT_EQ(table.substr(0, table.find('\n')),
            "phi,velocity,friction,seed,V_mean,V_stderr,V_rel_mean,F_drag_mean,F_drag_stderr,steps,state_digest,dir");
  EXPECT_EQ(std::count(table.begin(), table.end(), '\n'), 4);  // header + 3 points
  for (const char* v : {"0.1", "0.2", "0.3"}) {
    const fs::path dir = root / ("v_out/phi0.76_V" + std::string(v) + "_seed1");
    ASSERT_TRUE(fs::exists(dir / "summary.json")) << dir;
    const auto t = nlohmann::json::parse(slurp(dir / "summary.json")).at("tracer");
    EXPECT_EQ(t.at("drive").get<std::string>(), "velocity");
    EXPECT_EQ(t.at("V_drive").get<double>(), std::stod(v));
  }
  fs::remove(root / "v_out/results.csv");
  ASSERT_EQ(sh(kBinary + " collect " + path), 0);
  EXPECT_EQ(slurp(root / "v_out/results.csv"), table);
  std::vector<std::string> dirs;
  for (const char* v : {"0.1", "0.2", "0.3"}) dirs.push_back((root / ("v_out/phi0.76_V" + std::string(v) + "_seed1")).string());
  out = output_of(kBinary + " fit " + dirs[0] + " " + dirs[1] + " " + dirs[2] + " --out " + (root / "fit").string(), &code);
  ASSERT_EQ(code, 0) << out;
  const auto fit = nlohmann::json::parse(slurp(root / "fit.json"));
  EXPECT_EQ(fit.at("drive").get<std::string>(), "velocity");
  const auto& d = fit.at("densities").at(0);
  EXPECT_EQ(d.at("points").get<int>(), 3);
  EXPECT_TRUE(d.at("ok").get<bool>());
  EXPECT_GT(d.at("alpha").get<double>(), 0.0);
  EXPECT_TRUE(d.at("F0").is_number());

  const std::string both =
      write_manifest(root, "both.toml", "x", "phi = [0.76]\nforce = [0.5]\nvelocity = [0.1]\nseed = [1]\n", 10);
  out = output_of(kBinary + " sweep " + both, &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_NE(out.find("varies force or velocity, not both"), std::string::npos) << out;
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + (root / "forced").string() +
               " --quiet --steps 300" + dragsim_test::ci_scene_sets()),
            0);
  out = output_of(kBinary + " fit " + dirs[0] + " " + (root / "forced").string() + " --out " + (root / "mixed").string(),
                  &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_NE(out.find("fit them apart"), std::string::npos) << out;
  fs::remove_all(root);
}
