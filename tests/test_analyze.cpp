// `dragsim analyze` replays a window once for every analysis asked for; its files must equal,
// byte for byte, those of `dragsim fields`, `surface` and `chains` on the same window.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "tests/ci_scene.hpp"
#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::kDemo;
using dragsim_test::sh;
using dragsim_test::slurp;

namespace fs = std::filesystem;

namespace {

class Analyze : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = dragsim_test::fresh_dir("analyze");
    ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + (root_ / "run").string() +
                 " --quiet --steps 900" + dragsim_test::ci_scene_sets() + " --set tracer.force=1"
                 " --set output.checkpoint_every=250"),
              0);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static fs::path root_;
};
fs::path Analyze::root_;

// Every file under `dir` but the plots (matplotlib's PNGs are not this project's bytes).
std::vector<fs::path> data_files(const fs::path& dir) {
  std::vector<fs::path> files;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() != ".png") files.push_back(fs::relative(e.path(), dir));
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace

// The window starts between checkpoints (300 is replayed from 250) and the chain steps
// (300, 500, 700) are not all sample steps of the every-40 grid, so the pass must stop at
// the union of both; the separate commands each replay on their own.
TEST_F(Analyze, OnePassEqualsTheSeparateCommandsByteForByte) {
  const fs::path run = root_ / "run";
  const std::string window = " --from 300 --to 780 --every 40";
  ASSERT_EQ(sh(kBinary + " fields " + run.string() + window + " --bin 3 --half-width 12"), 0);
  ASSERT_EQ(sh(kBinary + " surface " + run.string() + window + " --bins 18"), 0);
  for (long step : {300, 500, 700}) ASSERT_EQ(sh(kBinary + " chains " + run.string() + " --step " + std::to_string(step)), 0);
  const fs::path separate = root_ / "separate";
  fs::create_directories(separate);
  for (const char* sub : {"fields", "surface", "chains"}) fs::rename(run / sub, separate / sub);

  ASSERT_EQ(sh(kBinary + " analyze " + run.string() + window +
               " --fields --bin 3 --half-width 12 --surface --bins 18 --chains-every 200 --threads 2"),
            0);
  const fs::path together = root_ / "together";
  fs::create_directories(together);
  for (const char* sub : {"fields", "surface", "chains"}) fs::rename(run / sub, together / sub);

  const std::vector<fs::path> expected = data_files(separate);
  ASSERT_EQ(data_files(together), expected);
  // fields .h5 .json .xmf, surface .csv .json, and per chain step .h5 .vtk .csv .json
  EXPECT_EQ(expected.size(), 3u + 2u + 3u * 4u);
  for (const fs::path& f : expected) {
    const std::string a = slurp(separate / f), b = slurp(together / f);
    EXPECT_FALSE(a.empty()) << f;
    EXPECT_TRUE(a == b) << f << " differs between analyze and the separate command";
  }
}

// Each refusal exits 2 and says why.
TEST_F(Analyze, RefusesAnEmptyRequestAndChainsBeforeAStep) {
  const std::string run = (root_ / "run").string();
  const std::pair<std::string, std::string> cases[] = {
      {" --from 300 --to 400", "ask for at least one of --fields, --surface, --chains-every"},
      {" --from 0 --to 400 --chains-every 100", "force chains need --from >= 1"},
      {" --from 0 --to 400 --fields", "the window must start at step 1 or later"},
      {" --from 400 --to 300 --fields", "--to >= --from"},
      {" --from 300 --to 1200 --fields", "beyond the run's last step 900"}};
  for (const auto& [args, why] : cases) {
    int code = 0;
    const std::string out = dragsim_test::output_of(kBinary + " analyze " + run + args, &code);
    EXPECT_EQ(code, 2) << args << ": " << out;
    EXPECT_NE(out.find(why), std::string::npos) << args << ": " << out;
  }
}

// Bad input to the analyses is refused (exit 2) with its reason: a grid too large to hold,
// before any replay (it ended in bad_alloc, exit 1), and an ensemble whose runs have other
// tracers, when the second run begins (their rings and bins would be mixed).
TEST_F(Analyze, RefusesAnImpossibleGridAndAMixedEnsemble) {
  const std::string run = (root_ / "run").string();
  int code = 0;
  std::string out = dragsim_test::output_of(kBinary + " fields " + run + " --from 300 --to 400 --bin 0.001 --half-width 100",
                                            &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_NE(out.find("bins a side; at most 4096"), std::string::npos) << out;
  const std::string other = (root_ / "other_tracer").string();
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + other +
               " --quiet --steps 500 --set box.lx=40 --set box.ly=30 --set tracer.diameter=4 --set tracer.force=1"),
            0);
  for (const char* command : {" fields ", " surface "}) {
    out = dragsim_test::output_of(kBinary + command + run + " " + other + " --from 300 --to 400", &code);
    EXPECT_EQ(code, 2) << command << out;
    EXPECT_NE(out.find("has another tracer diameter"), std::string::npos) << command << out;
  }
}
