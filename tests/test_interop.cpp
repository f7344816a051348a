// Interoperability: force chains rebuilt by replay equal the live run's frames bitwise, and
// exported states round-trip through --initial and open as VTK and CSV.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "checkpoint/checkpoint.hpp"
#include "engine/simulation.hpp"
#include "replay/event_stream.hpp"
#include "tools/src/initial_state.hpp"
#include "checkpoint/scenario.hpp"

#include "tests/ci_scene.hpp"
#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::kDemo;
using dragsim_test::sh;

namespace fs = std::filesystem;
using namespace dragsim;

namespace {


class Interop : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = dragsim_test::fresh_dir("interop");
    ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + (root_ / "run").string() +
                 " --quiet --steps 900" + dragsim_test::ci_scene_sets() + " --set tracer.force=1"
                 " --set output.checkpoint_every=250 --set output.force_chain_every=100"),
              0);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static fs::path root_;
};
fs::path Interop::root_;

std::uint64_t bits(double v) {
  std::uint64_t b;
  std::memcpy(&b, &v, sizeof b);
  return b;
}

}  // namespace

// `dragsim chains DIR --step K` replays from the checkpoint before K and must give exactly
// the frame the live run wrote at K (every pair, every force bit), at a checkpoint step
// and between checkpoints; it writes the HDF5, VTK, CSV and JSON files.
TEST_F(Interop, ChainsByReplayEqualTheLiveFrameBitwise) {
  const fs::path run = root_ / "run";
  std::map<long, ForceChainFrame> live;
  for (const Event& e : read_event_stream((run / "events/events.dse").string()).events)
    if (auto f = std::get_if<ForceChainFrame>(&e)) live[f->step] = *f;
  for (long step : {500L, 700L}) {
    ASSERT_EQ(sh(kBinary + " chains " + run.string() + " --step " + std::to_string(step)), 0);
    const fs::path base = run / "chains" / ("step_" + std::to_string(step));
    for (const char* ext : {".h5", ".vtk", ".csv", ".json"}) EXPECT_TRUE(fs::exists(base.string() + ext)) << ext;
    std::ifstream csv(base.string() + ".csv");
    std::string line;
    std::getline(csv, line);
    const ForceChainFrame& frame = live.at(step);
    ASSERT_GT(frame.first.size(), 50u);
    std::size_t k = 0;
    for (; std::getline(csv, line); ++k) {
      ASSERT_LT(k, frame.first.size());
      std::istringstream row(line);
      std::string cell[4];
      for (auto& c : cell) std::getline(row, c, ',');
      EXPECT_EQ(std::stoul(cell[0]), frame.first[k]);
      EXPECT_EQ(std::stoul(cell[1]), frame.second[k]);
      EXPECT_EQ(bits(std::strtod(cell[2].c_str(), nullptr)), bits(frame.normal_force[k])) << "contact " << k;
      EXPECT_EQ(bits(std::strtod(cell[3].c_str(), nullptr)), bits(frame.tangential_force[k])) << "contact " << k;
    }
    EXPECT_EQ(k, frame.first.size());
    std::ifstream js(base.string() + ".json");
    const auto j = nlohmann::json::parse(js);
    EXPECT_EQ(j.at("contacts").get<std::size_t>(), frame.first.size());
    EXPECT_GT(j.at("coordination_number").get<double>(), 0.0);
  }
  // Force chains need a replayed step: at the first checkpoint there is nothing to replay.
  EXPECT_EQ(sh(kBinary + " chains " + run.string() + " --step 0"), 2);
}

// Export as a LAMMPS data file (grains only) and read back through the --initial reader:
// the same positions and diameters, bit for bit; a run starts from it. CSV and VTK carry
// every body.
TEST_F(Interop, ExportedStatesRoundTripAndOpenElsewhere) {
  const fs::path run = root_ / "run";
  const fs::path data = root_ / "state.data", csv = root_ / "state.csv", vtk = root_ / "state.vtk";
  ASSERT_EQ(sh(kBinary + " export " + run.string() + " --step 600 --out " + data.string()), 0);
  ASSERT_EQ(sh(kBinary + " export " + run.string() + " --step 600 --out " + csv.string()), 0);
  ASSERT_EQ(sh(kBinary + " export " + (run / "checkpoints/step_000000000500.h5").string() + " --out " + vtk.string()), 0);
  // The state at 600, independently: replay from the 500 checkpoint here.
  const Checkpoint c = read_checkpoint((run / "checkpoints/step_000000000500.h5").string());
  Scenario s;
  s.apply_text(c.meta.scenario_toml, "stored");
  Simulation sim = Simulation::restore(s.model(), c.state, c.meta.has_tracer);
  sim.run(100);
  const GrainSet g = read_initial_state(data.string());
  ASSERT_EQ(g.x.size(), sim.bodies().size() - 1);
  for (std::size_t i = 0; i < g.x.size(); ++i) {
    EXPECT_EQ(bits(g.x[i]), bits(sim.bodies().x[i + 1])) << i;
    EXPECT_EQ(bits(g.y[i]), bits(sim.bodies().y[i + 1])) << i;
    EXPECT_EQ(bits(g.diameter[i]), bits(2.0 * sim.bodies().radius[i + 1])) << i;
  }
  EXPECT_EQ(sh(kBinary + " run " + kDemo + " --out " + (root_ / "from_export").string() + " --initial " + data.string() +
               " --quiet --steps 50" + dragsim_test::ci_scene_sets()),
            0);
  std::ifstream in(csv);
  std::string line;
  long rows = -1;
  while (std::getline(in, line)) ++rows;
  EXPECT_EQ(rows, static_cast<long>(sim.bodies().size()));
  std::ifstream v(vtk);
  std::stringstream text;
  text << v.rdbuf();
  EXPECT_NE(text.str().find("POINTS " + std::to_string(sim.bodies().size()) + " double"), std::string::npos);
  EXPECT_NE(text.str().find("SCALARS radius double 1"), std::string::npos);
  EXPECT_EQ(sh(kBinary + " export " + run.string() + " --out " + (root_ / "x.unknown").string()), 2);
}
