// Trajectories for other tools: `dragsim export DIR --from --to --every --out FILE` writes GSD,
// H5MD or a ParaView series from one replay pass. Each file is read by the tool people use
// (gsd 2.7, MDAnalysis 2.4.2, an XML parser; tests/check_trajectory.py) and compared with
// states that `dragsim replay --step K` rebuilds on its own, read with h5py. Without Debian's
// python3, numpy, h5py, gsd or MDAnalysis these tests fail, naming which.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "tests/ci_scene.hpp"
#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::kDemo;
using dragsim_test::output_of;
using dragsim_test::sh;
using dragsim_test::slurp;

namespace fs = std::filesystem;

namespace {

const std::string kPython = "/usr/bin/python3";
const std::string kScript = std::string(DRAGSIM_SOURCE_DIR) + "/tests/check_trajectory.py";
// Off the checkpoint grid (checkpoints every 250 steps), across two checkpoints.
const std::string kWindow = " --from 310 --to 790 --every 120";
const std::string kSteps = "310,430,550,670,790";

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// Debian's python3 and every module the checker imports, each named when it is missing;
// asked once (importing MDAnalysis takes seconds).
::testing::AssertionResult python_ready() {
  static const std::string missing = [] {
    if (!fs::exists(kPython)) return kPython + " is missing: apt-get install python3";
    const std::string probe =
        "import importlib\n"
        "for m, p in (('numpy', 'python3-numpy'), ('h5py', 'python3-h5py'), ('gsd.hoomd', 'python3-gsd'),\n"
        "             ('MDAnalysis', 'python3-mdanalysis')):\n"
        "    try:\n"
        "        importlib.import_module(m)\n"
        "    except Exception as e:\n"
        "        print('python module %s is missing: apt-get install %s (%s)' % (m, p, e))\n";
    int code = 0;
    const std::string out = output_of(kPython + " -W ignore -c " + quote(probe), &code);
    // (MDAnalysis prints deprecation warnings of its own, whatever -W says.)
    return code == 0 && out.find("is missing") == std::string::npos ? std::string()
                                                                     : out + " (exit " + std::to_string(code) + ")";
  }();
  if (missing.empty()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << missing;
}

class Trajectory : public ::testing::Test {
 protected:
  // One small run (900 steps, checkpoints every 250), its window exported in the three
  // formats, and two of the window's states replayed on their own.
  static void SetUpTestSuite() {
    root_ = dragsim_test::fresh_dir("trajectory");
    const std::string run = (root_ / "run").string();
    ran_ = sh(kBinary + " run " + kDemo + " --out " + quote(run) +
              " --quiet --steps 900" + dragsim_test::ci_scene_sets() + " --set tracer.force=1"
              " --set output.checkpoint_every=250") == 0;
    for (const char* ext : {"gsd", "h5md", "pvd"})
      exported_ = exported_ && ran_ &&
                  sh(kBinary + " export " + quote(run) + kWindow + " --out " + quote(file(ext).string())) == 0;
    for (long step : {430L, 790L})
      replayed_ = replayed_ && ran_ &&
                  sh(kBinary + " replay " + quote(run) + " --step " + std::to_string(step) + " --out " +
                     quote(state(step).string())) == 0;
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static fs::path file(const std::string& ext) { return root_ / ("window." + ext); }
  static fs::path state(long step) { return root_ / ("state_" + std::to_string(step) + ".h5"); }

  // The checker on one export; the test fails with its words.
  static void check(const std::string& format) {
    ASSERT_TRUE(python_ready());
    ASSERT_TRUE(ran_) << "the dragsim run failed";
    ASSERT_TRUE(exported_) << "an export failed";
    ASSERT_TRUE(replayed_) << "a replay failed";
    const std::string command = "HDF5_PLUGIN_PATH=" + quote(DRAGSIM_HDF5_PLUGIN_DIR) + " " + kPython + " " +
                                quote(kScript) + " " + format + " " + quote(file(format).string()) + " --steps " +
                                kSteps + " --lx 40 --ly 30 --dt 0.002 --state 430=" + quote(state(430).string()) +
                                " --state 790=" + quote(state(790).string());
    int code = 0;
    const std::string out = output_of(command, &code);
    EXPECT_EQ(code, 0) << command << "\n" << out;
    EXPECT_NE(out.find("equals the replayed state"), std::string::npos) << out;
  }

  static fs::path root_;
  static bool ran_, exported_, replayed_;
};
fs::path Trajectory::root_;
bool Trajectory::ran_ = false, Trajectory::exported_ = true, Trajectory::replayed_ = true;

// Runs dragsim with these arguments in the background and SIGKILLs it once `started` holds
// (it is writing); true if the kill landed while it ran.
bool kill_when(const std::vector<std::string>& args, const std::function<bool()>& started) {
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> argv;
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    freopen("/dev/null", "w", stdout);
    freopen("/dev/null", "w", stderr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  for (int k = 0; k < 20000 && !started(); ++k) std::this_thread::sleep_for(std::chrono::microseconds(500));
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFSIGNALED(status);
}

}  // namespace

// gsd.hoomd reads the GSD file: 5 frames at the window's steps, N, the three types, the 2D
// box, and positions (centred: x - lx/2, y - ly/2, as float64), velocities, images, sizes,
// masses and spins equal to the replayed states bit for bit.
TEST_F(Trajectory, GsdReadByGsdEqualsTheReplayedStates) { check("gsd"); }

// MDAnalysis reads the H5MD file (n_frames, n_atoms, box, steps, times) with positions and
// velocities that are the float32 rounding of the replayed doubles, which the file holds
// bit for bit (read with h5py).
TEST_F(Trajectory, H5mdReadByMDAnalysisEqualsTheReplayedStates) { check("h5md"); }

// The .pvd parses as a VTK collection naming two existing files a frame; the bodies' file
// has N points at the replayed positions, the chains' file lines between touching bodies.
TEST_F(Trajectory, PvdSeriesNamesFilesThatHoldTheReplayedStates) { check("pvd"); }

// The same window exported again gives the same bytes (no times or paths of the moment).
TEST_F(Trajectory, SameWindowSameBytes) {
  ASSERT_TRUE(exported_);
  const std::string run = (root_ / "run").string();
  for (const char* ext : {"gsd", "h5md"}) {
    const fs::path again = root_ / (std::string("again.") + ext);
    ASSERT_EQ(sh(kBinary + " export " + quote(run) + kWindow + " --out " + quote(again.string())), 0);
    EXPECT_EQ(slurp(again), slurp(file(ext))) << ext;
    EXPECT_GT(fs::file_size(again), 100000u) << ext;
  }
}

// Every refusal exits 2 with a message naming the problem, and writes nothing.
TEST_F(Trajectory, BadInputIsRefusedNamingIt) {
  ASSERT_TRUE(ran_);
  const std::string run = quote((root_ / "run").string());
  const fs::path bad = root_ / "bad";
  fs::create_directories(bad);
  const std::string out = quote((bad / "t.gsd").string());
  std::ofstream(bad / "a_file") << "x";
  fs::create_directories(bad / "mine");
  std::ofstream(bad / "mine" / "notes.txt") << "someone else's";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {quote((root_ / "run/checkpoints/step_000000000250.h5").string()) + kWindow + " --out " + out,
       "is a file (a checkpoint holds one state)"},
      {run + " --from 800 --to 1000 --out " + out, "beyond the run's last step 900"},
      {run + " --from 0 --to 400 --out " + out, "step 1 or later"},
      {run + " --from 500 --to 400 --out " + out, "the window is empty"},
      {run + " --from 310 --out " + out, "needs both --from and --to"},
      {run + " --step 400" + kWindow + " --out " + out, "not both"},
      {run + kWindow + " --out " + quote((bad / "t.xyz").string()), "cannot tell the format of"},
      {run + kWindow + " --out " + quote((bad / "t.vtk").string()), "write it as .gsd, .h5md or .pvd"},
      {run + " --step 400 --out " + out, "is a trajectory format"},
      {quote((root_ / "no_such_run").string()) + kWindow + " --out " + out, "does not exist"},
      {run + kWindow + " --out " + quote((bad / "a_file" / "t.h5md").string()), "is not a directory"},
      {run + kWindow + " --out " + quote((bad / "mine.pvd").string()), "notes.txt, which no export wrote"},
  };
  for (const auto& [args, message] : cases) {
    int code = 0;
    const std::string said = output_of(kBinary + " export " + args, &code);
    EXPECT_EQ(code, 2) << args << "\n" << said;
    EXPECT_NE(said.find(message), std::string::npos) << args << "\n" << said;
  }
  std::vector<std::string> left;
  for (const auto& e : fs::directory_iterator(bad)) left.push_back(e.path().filename().string());
  std::sort(left.begin(), left.end());
  EXPECT_EQ(left, (std::vector<std::string>{"a_file", "mine"}));
  EXPECT_EQ(slurp(bad / "mine" / "notes.txt"), "someone else's");
}

// A SIGKILL in the middle of an export leaves the earlier file (or series) under the final
// name whole and untouched, never part of the new one; the next export replaces what the
// killed one left.
TEST_F(Trajectory, KilledExportLeavesNoPartFileUnderItsName) {
  ASSERT_TRUE(ran_);
  const std::string run = (root_ / "run").string();
  const std::string long_window = " --from 1 --to 900 --every 1";
  // One file: the writer's temporary file appears before the replay starts.
  const fs::path gsd = root_ / "killed.gsd";
  ASSERT_EQ(sh(kBinary + " export " + quote(run) + kWindow + " --out " + quote(gsd.string())), 0);
  const std::string before = slurp(gsd);
  const fs::path tmp = gsd.string() + ".tmp";
  EXPECT_TRUE(kill_when({kBinary, "export", run, "--from", "1", "--to", "900", "--every", "1", "--out", gsd.string()},
                        [&] { return fs::exists(tmp) && fs::file_size(tmp) > 4096; }))
      << "the export ended before the kill";
  EXPECT_EQ(slurp(gsd), before) << "the kill changed the file under its final name";
  ASSERT_EQ(sh(kBinary + " export " + quote(run) + long_window + " --out " + quote(gsd.string())), 0);
  EXPECT_FALSE(fs::exists(tmp));
  EXPECT_GT(fs::file_size(gsd), before.size());

  // A series: the frames go to killed.tmp/, which replaces killed/ only when all are there.
  const fs::path pvd = root_ / "killed.pvd", frames = root_ / "killed", pending = root_ / "killed.tmp";
  ASSERT_EQ(sh(kBinary + " export " + quote(run) + kWindow + " --out " + quote(pvd.string())), 0);
  const std::string pvd_before = slurp(pvd);
  auto listing = [](const fs::path& dir) {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  };
  const std::vector<std::string> frames_before = listing(frames);
  ASSERT_EQ(frames_before.size(), 10u);
  EXPECT_TRUE(kill_when({kBinary, "export", run, "--from", "1", "--to", "900", "--every", "1", "--out", pvd.string()},
                        [&] {
                          std::error_code e;
                          return fs::is_directory(pending, e) &&
                                 std::distance(fs::directory_iterator(pending, e), fs::directory_iterator()) >= 6;
                        }))
      << "the export ended before the kill";
  EXPECT_EQ(slurp(pvd), pvd_before);
  EXPECT_EQ(listing(frames), frames_before);
  ASSERT_EQ(sh(kBinary + " export " + quote(run) + kWindow + " --out " + quote(pvd.string())), 0);
  EXPECT_FALSE(fs::exists(pending));
  EXPECT_EQ(slurp(pvd), pvd_before);
  EXPECT_EQ(listing(frames), frames_before);
}
