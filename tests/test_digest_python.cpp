// A digest anyone can recompute (README.md, "Checking a digest by hand"): the script
// tests/digest_from_hdf5.py, with only h5py and python3-xxhash and nothing of dragsim, gives
// from a checkpoint's HDF5 arrays the state digest that the engine recorded in it. Without
// /usr/bin/python3, numpy, h5py or xxhash these tests fail, naming which: the auditor's
// check must never quietly not run.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "checkpoint/scenario.hpp"
#include "engine/simulation.hpp"

#include "tests/ci_scene.hpp"
#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::kDemo;
using dragsim_test::output_of;
using dragsim_test::sh;

namespace fs = std::filesystem;
using namespace dragsim;

namespace {

const std::string kPython = "/usr/bin/python3";
const std::string kScript = std::string(DRAGSIM_SOURCE_DIR) + "/tests/digest_from_hdf5.py";

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// Debian's python3 and every module the script imports, each named when it is missing.
::testing::AssertionResult python_ready() {
  if (!fs::exists(kPython))
    return ::testing::AssertionFailure() << kPython << " is missing: apt-get install python3 (tools/setup.sh)";
  for (auto [module, package] : {std::pair{"numpy", "python3-numpy"}, {"h5py", "python3-h5py"},
                                 {"xxhash", "python3-xxhash"}}) {
    int code = 0;
    const std::string out = output_of(kPython + " -c " + quote(std::string("import ") + module), &code);
    if (code != 0)
      return ::testing::AssertionFailure() << "python module " << module << " is missing from " << kPython
                                           << ": apt-get install " << package << " (tools/setup.sh)\n" << out;
  }
  return ::testing::AssertionSuccess();
}

// The script on these files, with the build's zstd plugin: one digest a line, or the test
// fails with the script's own words.
std::vector<std::string> python_digests(const std::vector<fs::path>& files, std::string* errors = nullptr) {
  std::string command = "HDF5_PLUGIN_PATH=" + quote(DRAGSIM_HDF5_PLUGIN_DIR) + " " + kPython + " " + quote(kScript);
  for (const fs::path& f : files) command += " " + quote(f.string());
  int code = 0;
  const std::string out = output_of(command, &code);
  if (errors) *errors = out;
  EXPECT_EQ(code, 0) << command << "\n" << out;
  std::vector<std::string> lines;
  std::istringstream in(out);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// A small frictional run between walls: 300 steps with checkpoints at 0, 150 and 300.
class DigestPython : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = dragsim_test::fresh_dir("digest_python");
    ran_ = sh(kBinary + " run " + kDemo + " --out " + quote((root_ / "run").string()) +
              " --quiet --steps 300" + dragsim_test::ci_scene_sets() +
              " --set grains.mu_s=0.2 --set walls.mu_s=0.2 --set output.checkpoint_every=150") == 0;
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static fs::path checkpoint(long step) {
    char name[32];
    std::snprintf(name, sizeof name, "step_%012ld.h5", step);
    return root_ / "run" / "checkpoints" / name;
  }
  static fs::path root_;
  static bool ran_;
};
fs::path DigestPython::root_;
bool DigestPython::ran_ = false;

}  // namespace

// The start, middle and end checkpoints: the script gives each one's recorded digest, and
// the last one's is summary.json's. The end state has tangential and wall springs, so every
// part of the layout is in play.
TEST_F(DigestPython, ScriptGivesEveryCheckpointsRecordedDigest) {
  ASSERT_TRUE(python_ready());
  ASSERT_TRUE(ran_) << "the dragsim run failed";
  const std::vector<fs::path> files = {checkpoint(0), checkpoint(150), checkpoint(300)};
  for (const fs::path& f : files) ASSERT_TRUE(fs::exists(f)) << f;
  const std::vector<std::string> got = python_digests(files);
  ASSERT_EQ(got.size(), files.size());
  for (std::size_t k = 0; k < files.size(); ++k)
    EXPECT_EQ(got[k], hex_digest(read_checkpoint(files[k].string()).meta.state_digest)) << files[k];

  std::ifstream summary(root_ / "run" / "summary.json");
  EXPECT_EQ(got.back(), nlohmann::json::parse(summary).at("state_digest").get<std::string>());

  const EngineState end = read_checkpoint(checkpoint(300).string()).state;
  EXPECT_GT(end.springs.size(), 50u) << "too few tangential springs to test their part of the layout";
  auto nonzero = [](const PageArray<double>& v) {
    return std::count_if(v.begin(), v.end(), [](double s) { return s != 0.0; });
  };
  EXPECT_GT(nonzero(end.wall_spring_bottom) + nonzero(end.wall_spring_top), 0) << "no wall spring is in play";
}

// Every field of the layout on its own: one value changed (by one ulp, or one image) in a
// copy of the end state changes the engine's digest, and the script still agrees with the
// engine on that copy. A field left out, or put in the wrong place, by either side fails.
TEST_F(DigestPython, ScriptAndEngineAgreeOnEveryFieldOfTheLayout) {
  ASSERT_TRUE(python_ready());
  ASSERT_TRUE(ran_) << "the dragsim run failed";
  const Checkpoint original = read_checkpoint(checkpoint(300).string());
  Scenario scenario;
  scenario.apply_text(original.meta.scenario_toml, "stored");
  const Model model = scenario.model();
  const std::uint64_t digest = original.meta.state_digest;
  ASSERT_EQ(Simulation::restore(model, original.state, original.meta.has_tracer).state_digest(), digest);
  ASSERT_FALSE(original.state.springs.empty());

  auto ulp = [](PageArray<double>& v, std::size_t i) { v[i] = std::nextafter(v[i], INFINITY); };
  const std::size_t i = 17, last = original.state.bodies.size() - 1;
  // A wall spring counts only on a body that touches its wall (restore drops the others).
  const Bodies& b = original.state.bodies;
  std::size_t at_bottom = 0, at_top = 0;
  for (std::size_t k = 1; k < b.size(); ++k) {
    if (at_bottom == 0 && b.radius[k] - b.y[k] > 0.0) at_bottom = k;
    if (at_top == 0 && b.y[k] + b.radius[k] - model.box_y > 0.0) at_top = k;
  }
  ASSERT_NE(at_bottom, 0u) << "no grain touches the bottom wall";
  ASSERT_NE(at_top, 0u) << "no grain touches the top wall";
  const std::vector<std::pair<std::string, std::function<void(EngineState&)>>> changes = {
      {"step", [](EngineState& s) { s.step += 1; }},
      {"x", [&](EngineState& s) { ulp(s.bodies.x, i); }},
      {"y", [&](EngineState& s) { ulp(s.bodies.y, last); }},
      {"image_x", [&](EngineState& s) { s.bodies.image_x[i] += 1; }},
      {"image_y", [&](EngineState& s) { s.bodies.image_y[i] -= 1; }},
      {"vx", [&](EngineState& s) { ulp(s.bodies.vx, i); }},
      {"vy", [&](EngineState& s) { ulp(s.bodies.vy, i); }},
      {"omega", [&](EngineState& s) { ulp(s.bodies.omega, i); }},
      {"fx", [&](EngineState& s) { ulp(s.bodies.fx, 0); }},
      {"fy", [&](EngineState& s) { ulp(s.bodies.fy, i); }},
      {"torque", [&](EngineState& s) { ulp(s.bodies.torque, last); }},
      {"wall spring bottom", [&](EngineState& s) { ulp(s.wall_spring_bottom, at_bottom); }},
      {"wall spring top", [&](EngineState& s) { ulp(s.wall_spring_top, at_top); }},
      {"a tangential spring", [](EngineState& s) { s.springs.back().xi = std::nextafter(s.springs.back().xi, INFINITY); }},
      {"a tangential spring set to -0.0 (non-zero bits: it counts)", [](EngineState& s) { s.springs.front().xi = -0.0; }},
      {"a tangential spring set to 0.0 (left out)", [](EngineState& s) { s.springs[s.springs.size() / 2].xi = 0.0; }},
  };
  std::vector<fs::path> files;
  std::vector<std::string> expected;
  for (std::size_t k = 0; k < changes.size(); ++k) {
    Checkpoint c = original;
    changes[k].second(c.state);
    c.meta.state_digest = Simulation::restore(model, c.state, c.meta.has_tracer).state_digest();
    EXPECT_NE(c.meta.state_digest, digest) << changes[k].first << " does not change the engine's digest";
    files.push_back(root_ / ("changed_" + std::to_string(k) + ".h5"));
    write_checkpoint(files.back().string(), c.state, c.meta);
    expected.push_back(hex_digest(c.meta.state_digest));
  }
  const std::vector<std::string> got = python_digests(files);
  ASSERT_EQ(got.size(), files.size());
  for (std::size_t k = 0; k < files.size(); ++k) EXPECT_EQ(got[k], expected[k]) << changes[k].first;
}

// The script names what it lacks: a module it cannot import, or the zstd plugin.
TEST_F(DigestPython, ScriptNamesWhatItLacks) {
  ASSERT_TRUE(python_ready());
  ASSERT_TRUE(ran_) << "the dragsim run failed";
  const std::string file = quote(checkpoint(300).string());
  for (const char* module : {"h5py", "xxhash"}) {
    // The module made unimportable for this one run.
    const std::string hide = "import sys; sys.modules['" + std::string(module) + "'] = None; sys.argv = sys.argv[1:]; "
                             "exec(compile(open(sys.argv[0]).read(), sys.argv[0], 'exec'))";
    int code = 0;
    const std::string out = output_of(kPython + " -c " + quote(hide) + " " + quote(kScript) + " " + file, &code);
    EXPECT_NE(code, 0) << out;
    EXPECT_NE(out.find(std::string("cannot import ") + module), std::string::npos) << out;
  }
  const fs::path empty = root_ / "no-plugins";
  fs::create_directories(empty);
  int code = 0;
  const std::string out =
      output_of("HDF5_PLUGIN_PATH=" + quote(empty.string()) + " " + kPython + " " + quote(kScript) + " " + file, &code);
  EXPECT_NE(code, 0) << out;
  EXPECT_NE(out.find("HDF5_PLUGIN_PATH"), std::string::npos) << out;
}
