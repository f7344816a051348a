// Stability stress tests at CI scale (issue: speed and robustness). Each case either stays
// correct (energy bounded by what F_ex put in, so no runaway speeds; expect_energy_bounded)
// or refuses with a message that names the problem.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/restore.hpp"
#include "checkpoint/run_directory.hpp"
#include "engine/simulation.hpp"
#include "tests/ci_scene.hpp"

namespace fs = std::filesystem;
using namespace dragsim;

namespace {

const std::string kBinary = DRAGSIM_BINARY;
const std::string kDemo = std::string(DRAGSIM_SOURCE_DIR) + "/scenarios/demo.toml";
const std::string kSmall = " --quiet" + dragsim_test::ci_scene_sets();

struct Outcome {
  int code;
  std::string output;
  fs::path dir;
};

Outcome run(const std::string& name, const std::string& args) {
  const fs::path dir = fs::temp_directory_path() / ("dragsim_stress_" + std::to_string(getpid()) + "_" + name);
  fs::remove_all(dir);
  const std::string command = kBinary + " run " + kDemo + " --out " + dir.string() + kSmall + " " + args + " 2>&1";
  std::string text;
  FILE* p = popen(command.c_str(), "r");
  char buf[4096];
  while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) text.append(buf, n);
  const int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, text, dir};
}

// Removes this process's run directories when the suite ends.
class StressCleanup : public ::testing::Environment {
 public:
  void TearDown() override {
    const std::string prefix = "dragsim_stress_" + std::to_string(getpid()) + "_";
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(fs::temp_directory_path(), ec))
      if (e.path().filename().string().rfind(prefix, 0) == 0) fs::remove_all(e.path(), ec);
  }
};
[[maybe_unused]] ::testing::Environment* const kStressCleanup =
    ::testing::AddGlobalTestEnvironment(new StressCleanup);

nlohmann::json summary(const fs::path& dir) {
  std::ifstream in(dir / "summary.json");
  return nlohmann::json::parse(in);
}

// What "stable" means for a run that goes on: energy is only put in by F_ex and only taken
// out by dashpots, friction and rolling resistance, so the final kinetic plus elastic energy
// cannot exceed the start's plus the work F_ex did on the tracer (F_ex times its travel
// along -x, from tracer.csv's unwrapped x). A numerical blow-up makes energy and breaks this.
// The 1% slack covers the integrator's O(dt^2) energy error (4e-7 over 100 tau measured,
// README "Choosing dt"). From it follows the speed bound: no body of mass m moves faster than
// sqrt(2 E_max / m).
void expect_energy_bounded(const fs::path& dir, double force) {
  const auto energy = [](const fs::path& path, std::vector<double>* speeds, double* min_mass) {
    Checkpoint c = read_checkpoint(path.string());
    const Simulation sim = restore_simulation(std::move(c), 1, path.string());
    if (speeds) {
      const Bodies& b = sim.bodies();
      *min_mass = INFINITY;
      for (std::size_t i = 0; i < b.size(); ++i) {
        speeds->push_back(std::hypot(b.vx[i], b.vy[i]));
        *min_mass = std::min(*min_mass, b.mass[i]);
      }
    }
    return sim.kinetic_energy() + sim.elastic_energy();
  };
  const RunDirectory run(dir);
  const auto all = run.list_checkpoints();
  ASSERT_GE(all.size(), 2u) << dir;
  std::ifstream csv(run.tracer_csv());
  std::string line, first, last;
  std::getline(csv, line);  // header
  while (std::getline(csv, line))
    if (!line.empty()) (first.empty() ? first : last) = line;
  auto x_of = [](const std::string& row) { return std::stod(row.substr(row.find(',', row.find(',') + 1) + 1)); };
  ASSERT_FALSE(last.empty()) << dir;
  const double work = force * (x_of(first) - x_of(last));
  std::vector<double> speeds;
  double min_mass = 0.0;
  const double start = energy(all.front().second, nullptr, nullptr);
  const double end = energy(all.back().second, &speeds, &min_mass);
  const double bound = 1.01 * (start + std::max(work, 0.0)) + 1e-12;
  EXPECT_TRUE(std::isfinite(end)) << dir;
  EXPECT_LE(end, bound) << dir << ": energy " << end << " exceeds the start's " << start << " plus F_ex's work " << work;
  const double v_max = std::sqrt(2.0 * bound / min_mass);
  for (std::size_t i = 0; i < speeds.size(); ++i) ASSERT_LE(speeds[i], v_max) << dir << ": body " << i;
}

// Every checkpoint left behind must read back whole: a failure never damages one.
void expect_checkpoints_intact(const fs::path& dir) {
  int count = 0;
  for (const auto& e : fs::directory_iterator(dir / "checkpoints")) {
    EXPECT_EQ(e.path().extension(), ".h5") << e.path();
    EXPECT_NO_THROW(read_checkpoint(e.path().string())) << e.path();
    ++count;
  }
  EXPECT_GT(count, 0);
}

}  // namespace

// dt raised towards and past the stability limit: the engine detects the blow-up, names the
// step, the body and the cause (dt against the contact time), exits 1, and keeps the last
// good checkpoint. Small dt runs stay finite.
TEST(Stress, RaisingDtUntilBlowUpIsDetectedAndExplained) {
  bool blew_up = false;
  for (const char* dt : {"0.02", "0.1", "0.3", "0.6"}) {
    const Outcome o = run(std::string("dt_") + dt, std::string("--steps 5000 --set output.checkpoint_every=500 --set run.dt=") + dt);
    if (o.code == 0) {
      const auto s = summary(o.dir);
      EXPECT_FALSE(blew_up) << "dt " << dt << " ran although a smaller dt blew up";
      EXPECT_TRUE(s["tracer"]["V_mean"].is_number()) << "dt " << dt;
      continue;
    }
    blew_up = true;
    EXPECT_EQ(o.code, 1) << o.output;
    EXPECT_NE(o.output.find("blew up at step"), std::string::npos) << o.output;
    EXPECT_NE(o.output.find("body "), std::string::npos) << o.output;
    EXPECT_NE(o.output.find("dt too large for k_n and m: contact time is 2.62"), std::string::npos) << o.output;
    EXPECT_NE(o.output.find("the last checkpoint (step"), std::string::npos) << o.output;
    expect_checkpoints_intact(o.dir);
  }
  EXPECT_TRUE(blew_up) << "dt = 0.6 (a quarter of the contact time) must blow up";
}

// A very large F_ex (V* > 1): either a finite, bounded run or a clear refusal that blames
// the load (dt is fine here), never NaN in the results.
TEST(Stress, VeryLargeTracerForceRunsOrRefusesClearly) {
  for (const char* force : {"3", "20"}) {
    const Outcome o = run(std::string("force_") + force, std::string("--steps 4000 --set tracer.force=") + force);
    if (o.code == 0) {
      const auto s = summary(o.dir);
      ASSERT_TRUE(s["tracer"]["V_mean"].is_number()) << o.output;
      EXPECT_TRUE(std::isfinite(s["tracer"]["V_mean"].get<double>()));
      expect_energy_bounded(o.dir, std::stod(force));
    } else {
      EXPECT_EQ(o.code, 1) << o.output;
      EXPECT_NE(o.output.find("load too large for k_n"), std::string::npos) << o.output;
      expect_checkpoints_intact(o.dir);
    }
  }
}

// phi = 0.84, at jamming: a packing either comes out overlap-free or the run is refused
// (exit 2) with a message about jamming, within its FIRE budget.
TEST(Stress, PhiAtJammingPacksOrRefusesWithinBudget) {
  const Outcome o = run("phi084", "--steps 200 --set grains.phi=0.84 --set packing.max_iterations=200000");
  if (o.code == 0) {
    EXPECT_LT(summary(o.dir)["initial_state"]["largest_overlap"].get<double>(), 1e-6);
  } else {
    EXPECT_EQ(o.code, 2) << o.output;
    EXPECT_NE(o.output.find("jamming"), std::string::npos) << o.output;
    EXPECT_FALSE(fs::exists(o.dir)) << "a refused run leaves no directory behind";
  }
}

// Rolling resistance at 10x the default (zeta = 4470, zeta dt / I = 72 for a small grain):
// the exact update stays stable; the run ends with a finite, bounded state.
TEST(Stress, TenfoldRollingResistanceStaysStable) {
  const Outcome o = run("zeta4470", "--steps 5000 --set contact.rolling_resistance=4470");
  ASSERT_EQ(o.code, 0) << o.output;
  const auto s = summary(o.dir);
  EXPECT_TRUE(std::isfinite(s["tracer"]["V_mean"].get<double>()));
  expect_energy_bounded(o.dir, s["tracer"]["F_ex"].get<double>());
  // Engine level: a spinning grain decays exactly as exp(-zeta t / I), never reversing.
  Model m;
  m.box_x = m.box_y = 20;
  m.y_boundary = YBoundary::periodic;
  m.rolling_resistance = 4470;
  Bodies b;
  b.add(10, 10, 1.0, 1.0);
  b.omega[0] = 1.0;
  Simulation sim(m, b, false);
  for (int k = 1; k <= 20; ++k) {
    sim.step();
    EXPECT_GE(sim.bodies().omega[0], 0.0);
    const double exact = std::exp(-4470.0 * k * m.dt / b.inertia[0]);  // 1e-31 per step
    if (exact > 1e-290) {
      EXPECT_NEAR(sim.bodies().omega[0] / exact, 1.0, 1e-9) << "step " << k;
    }
  }
}

// Heavy initial overlaps from --initial: moderate ones (0.3 d) are warned about and released
// with bounded energy; absurd ones (0.7 d) are refused as bad input, naming the file.
TEST(Stress, HeavyInitialOverlapsAreReleasedOrRefused) {
  const fs::path dir = fs::temp_directory_path() / ("dragsim_stress_overlap_" + std::to_string(getpid()));
  fs::create_directories(dir);
  for (double overlap : {0.3, 0.7}) {
    const fs::path csv = dir / ("grains_" + std::to_string(overlap) + ".csv");
    std::ofstream out(csv);
    out << "x,y,diameter\n";
    // Pairs of small grains on a loose grid, each pair overlapping by `overlap`.
    for (int i = 0; i < 12; ++i)
      for (int j = 0; j < 8; ++j) {
        const double x = 2.0 + 3.0 * i, y = 2.0 + 3.5 * j;
        if (std::hypot(x - 20.0, y - 15.0) < 6.0) continue;
        out << x << "," << y << ",1\n" << x + 1.0 - overlap << "," << y << ",1\n";
      }
    out.close();
    const Outcome o = run("overlap_" + std::to_string(overlap), "--steps 3000 --initial " + csv.string());
    if (overlap < 0.5) {
      ASSERT_EQ(o.code, 0) << o.output;
      EXPECT_NE(o.output.find("heavy initial overlaps"), std::string::npos) << o.output;
      EXPECT_TRUE(std::isfinite(summary(o.dir)["tracer"]["V_mean"].get<double>()));
      expect_energy_bounded(o.dir, summary(o.dir)["tracer"]["F_ex"].get<double>());
    } else {
      EXPECT_EQ(o.code, 2) << o.output;
      EXPECT_NE(o.output.find("over half a small grain"), std::string::npos) << o.output;
      EXPECT_NE(o.output.find(csv.string()), std::string::npos) << o.output;
    }
  }
  fs::remove_all(dir);
}
