// The `dragsim` command line, run as a subprocess: outputs of `dragsim run`, reproducibility
// of the state digest (re-run, resolved scenario, thread count), and exit codes (0 ok,
// 2 bad input or usage, 1 failure while running) with messages that name the culprit.
#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/wait.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "replay/event_stream.hpp"
#include "tests/test_util.hpp"

using dragsim_test::kDemo;
using dragsim_test::slurp;

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;


std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

struct Result {
  int code = -1;
  std::string out, err;
  double seconds = 0;
};

// Runs the built dragsim with args (under `timeout` so a hang fails instead of blocking).
Result dragsim(const std::vector<std::string>& args, const fs::path& scratch) {
  static int counter = 0;
  const fs::path out = scratch / ("stdout." + std::to_string(counter));
  const fs::path err = scratch / ("stderr." + std::to_string(counter++));
  std::string cmd = fs::exists("/usr/bin/timeout") ? "/usr/bin/timeout 120 " : "";
  cmd += quote(DRAGSIM_BINARY);
  for (const std::string& a : args) cmd += " " + quote(a);
  cmd += " >" + quote(out.string()) + " 2>" + quote(err.string()) + " </dev/null";
  const auto start = std::chrono::steady_clock::now();
  const int status = std::system(cmd.c_str());
  Result r;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

// The tiny scene: demo.toml shrunk to 30 x 20 with a D = 4 tracer, 200 steps (~390 grains).
std::vector<std::string> tiny_run(const fs::path& out, std::vector<std::string> extra = {}) {
  std::vector<std::string> a = {"run", kDemo, "--out", out.string(), "--quiet", "--set", "box.lx=30",
                                "--set", "box.ly=20", "--set", "tracer.diameter=4", "--steps", "200"};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

Json summary_of(const fs::path& dir) { return Json::parse(slurp(dir / "summary.json")); }

std::string digest_of(const fs::path& dir) { return summary_of(dir).at("state_digest").get<std::string>(); }

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "'" << (haystack) << "' lacks '" << (needle) << "'"

// One tiny reference run shared by the suite (each run costs packing plus 200 steps).
class CliRun : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::string tmpl = (fs::temp_directory_path() / "dragsim_cli_XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    scratch_ = new fs::path(tmpl);
    reference_ = new fs::path(*scratch_ / "reference");
    reference_result_ = new Result(dragsim(tiny_run(*reference_), *scratch_));
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(*scratch_, ec);
    delete scratch_;
    delete reference_;
    delete reference_result_;
  }
  void SetUp() override {
    ASSERT_EQ(reference_result_->code, 0) << reference_result_->err;
  }
  static fs::path* scratch_;
  static fs::path* reference_;
  static Result* reference_result_;
};
fs::path* CliRun::scratch_ = nullptr;
fs::path* CliRun::reference_ = nullptr;
Result* CliRun::reference_result_ = nullptr;

// A run exits 0 and writes its output files; tracer.csv starts with the documented columns
// (extra ones follow) and has a row for the start state and every output.sample_every = 10
// steps (1 + 200 / 10 = 21 rows, an exact count).
TEST_F(CliRun, WritesAllOutputs) {
  for (const char* f : {"summary.json", "tracer.csv", "scenario.toml", "log.txt", "run.json",
                        "events/events.dse", "checkpoints/step_000000000000.h5", "checkpoints/step_000000000200.h5"})
    EXPECT_TRUE(fs::is_regular_file(*reference_ / f)) << f;
  std::ifstream csv(*reference_ / "tracer.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("step,time,x,y,vx,vy,fx_contact,fy_contact,omega,", 0), 0u) << header;
  int rows = 0;
  std::string line, last;
  while (std::getline(csv, line))
    if (!line.empty()) ++rows, last = line;
  EXPECT_EQ(rows, 21);
  EXPECT_EQ(last.rfind("200,", 0), 0u) << last;
  EXPECT_CONTAINS(slurp(*reference_ / "log.txt"), "done: step 200 (200 steps");
}

// summary.json carries every documented field, each checked against what it must be.
// phi is 392 grains (196 of d = 1, 196 of d = 1.4) over 30 x 20, known exactly (1e-12
// relative: only the sum's rounding); the free-area phi is the same area over lx ly - pi D^2/4;
// small-small restitution at eta_n 0.75 is MODEL.md's 0.140 (3 significant figures: 1e-3).
TEST_F(CliRun, SummaryHasDocumentedFields) {
  const Json s = summary_of(*reference_);
  EXPECT_EQ(s.at("steps").get<long>(), 200);
  const long grains = s.at("grains").get<long>();
  EXPECT_EQ(grains, 392);
  EXPECT_EQ(s.at("particles").get<long>(), grains + 1);
  const double phi = s.at("phi").get<double>();
  const double grain_area = 196 * M_PI / 4.0 * (1.0 + 1.4 * 1.4), box = 30.0 * 20.0, tracer = M_PI * 4.0;
  EXPECT_NEAR(phi, grain_area / box, 1e-12 * phi);
  EXPECT_NEAR(s.at("phi_free_area").get<double>(), phi * box / (box - tracer), 1e-12 * phi);
  const std::string digest = s.at("state_digest").get<std::string>();
  EXPECT_EQ(digest.size(), 16u);
  EXPECT_EQ(digest.find_first_not_of("0123456789abcdef"), std::string::npos) << digest;

  const Json& t = s.at("tracer");
  for (const char* k : {"V_mean", "V_rel_mean", "F_drag_mean"}) EXPECT_TRUE(t.at(k).is_number()) << k;
  EXPECT_DOUBLE_EQ(t.at("F_ex").get<double>(), 0.5);
  // The steady window: MSER-5 cuts at most half of the 21 samples, and what is left (11 here)
  // is too short for 16 blocks of two, so every standard error is null and blocks is 0.
  const Json& w = t.at("steady_window");
  EXPECT_EQ(w.at("last_step").get<long>(), 200);
  const long first = w.at("first_step").get<long>();
  EXPECT_TRUE(first >= 0 && first <= 100 && first % 10 == 0) << first;
  EXPECT_EQ(w.at("samples").get<long>(), (200 - first) / 10 + 1);
  EXPECT_EQ(w.at("blocks").get<long>(), 0);
  for (const char* k : {"V_stderr", "V_rel_stderr", "F_drag_stderr"}) EXPECT_TRUE(t.at(k).is_null()) << k;
  // The tracer moves from the first steps at F_ex = 0.5: never at rest.
  EXPECT_EQ(t.at("motion").get<std::string>(), "flowing");
  EXPECT_EQ(t.at("resting_fraction").get<double>(), 0.0);

  // The perfect fluid: MODEL.md's formula at the number-weighted grain-tracer e and the
  // paper's 70 degrees (frictional grains), F / (phi V^2) = ((3+2e)/2 - 2/3 sin^2) sin D 4/pi.
  const Json& pf = s.at("perfect_fluid");
  const double e = s.at("effective_restitution").at("grain_tracer_number_weighted").get<double>();
  EXPECT_EQ(pf.at("e_used").get<double>(), e);
  EXPECT_EQ(pf.at("theta0_deg").get<double>(), 70.0);
  const double sn = std::sin(70.0 * M_PI / 180.0);
  EXPECT_NEAR(pf.at("F_over_phi_per_V2").get<double>(), ((3 + 2 * e) / 2 - 2.0 / 3.0 * sn * sn) * sn * 4.0 * 4.0 / M_PI,
              1e-12);
  // The momentum balance: residual = F_ex + walls + plate, to round-off; this short run
  // accelerates, and the flag says so.
  const Json& mb = s.at("momentum_balance");
  EXPECT_EQ(mb.at("F_ex").get<double>(), -0.5);
  EXPECT_NEAR(mb.at("residual_x").get<double>(),
              -0.5 + mb.at("wall_tangential_x").get<double>() + mb.at("plate_friction_x").get<double>(), 1e-15);
  EXPECT_EQ(mb.at("flag").get<std::string>().rfind("not steady", 0), 0u) << mb.at("flag");
  EXPECT_NEAR(s.at("effective_restitution").at("small_small").get<double>(), 0.140, 1e-3);

  const std::string kernel = s.at("pair_kernel").get<std::string>();
  EXPECT_TRUE(kernel == "avx512" || kernel == "avx2" || kernel == "scalar") << kernel;
  EXPECT_GT(s.at("ns_per_particle_step").get<double>(), 0.0);
  const Json& m = s.at("memory");
  EXPECT_GT(m.at("rss_bytes").get<double>(), 0.0);
  // The engine's arrays: a few hundred bytes per particle (266 measured on the bench scene).
  const double engine = m.at("engine_bytes_per_particle").get<double>();
  EXPECT_TRUE(engine > 100.0 && engine < 1000.0) << engine;
}

#ifdef DRAGSIM_FTZ_PRELOAD
// Flush-to-zero and denormals-are-zero, set before main by a preloaded library (as one built
// with -ffast-math would), are cleared with a warning before any state is computed: the
// flags are clear at exit and the digest is the reference run's.
TEST_F(CliRun, FlushToZeroSetBeforeMainIsClearedWithAWarning) {
  const fs::path dir = *scratch_ / "ftz", report = *scratch_ / "ftz_report";
  setenv("LD_PRELOAD", DRAGSIM_FTZ_PRELOAD, 1);
  setenv("DRAGSIM_FTZ_REPORT", report.c_str(), 1);
  const Result r = dragsim(tiny_run(dir), *scratch_);
  unsetenv("LD_PRELOAD");
  unsetenv("DRAGSIM_FTZ_REPORT");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_CONTAINS(r.err, "flush-to-zero/denormals-are-zero set; clearing them");
  EXPECT_CONTAINS(slurp(report), "dragsim clear\n");
  EXPECT_EQ(slurp(report).find("dragsim set"), std::string::npos) << slurp(report);
  EXPECT_EQ(digest_of(dir), digest_of(*reference_));
}
#endif

// Provenance a reader can follow: summary.json, every checkpoint and the event stream's
// header name the source version (git commit, or a hash of the sources), the build, the
// resolved scenario's XXH64 (recomputable from scenario.toml) and the branch parent; run.json
// keeps the source version of the build that made the run.
TEST_F(CliRun, ProvenanceNamesTheSourcesTheScenarioAndTheBuild) {
  const Json p = summary_of(*reference_).at("provenance");
  const std::string source = p.at("source_version").get<std::string>();
  EXPECT_TRUE(source.rfind("git ", 0) == 0 || source.rfind("sha256 ", 0) == 0) << source;
  EXPECT_EQ(p.at("run_source_version").get<std::string>(), source);
  EXPECT_EQ(p.at("scenario_xxh64").get<std::string>(), dragsim::text_digest(slurp(*reference_ / "scenario.toml")));
  EXPECT_EQ(p.at("build").get<std::string>(), dragsim::build_fingerprint());
  EXPECT_EQ(p.at("branched_from").get<std::string>(), "");
  std::ifstream record(*reference_ / "run.json");
  EXPECT_EQ(Json::parse(record).at("source_version").get<std::string>(), source);
  const auto c = dragsim::read_checkpoint((*reference_ / "checkpoints/step_000000000200.h5").string());
  EXPECT_EQ(Json::parse(c.meta.provenance).at("scenario_xxh64"), p.at("scenario_xxh64"));
  EXPECT_EQ(Json::parse(c.meta.provenance).at("source_version").get<std::string>(), source);
  const auto stream = dragsim::read_event_stream((*reference_ / "events/events.dse").string());
  EXPECT_EQ(Json::parse(stream.provenance).at("scenario_xxh64"), p.at("scenario_xxh64"));
  const Result inspect = dragsim({"inspect", (*reference_ / "checkpoints/step_000000000200.h5").string()}, *scratch_);
  EXPECT_CONTAINS(inspect.out, "  source:      " + source);
  EXPECT_CONTAINS(inspect.out, "(same build: replays bitwise)");
}

// The written scenario.toml is complete: re-running it (no --set, no --steps) gives the same digest.
TEST_F(CliRun, ResolvedScenarioRerunsToSameDigest) {
  const fs::path again = *scratch_ / "from_resolved";
  const Result r = dragsim({"run", (*reference_ / "scenario.toml").string(), "--out", again.string(), "--quiet"},
                           *scratch_);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(summary_of(again).at("steps").get<long>(), 200);
  EXPECT_EQ(digest_of(again), digest_of(*reference_));
}

// Determinism: the same scenario twice gives the same digest (bitwise, so exact string equality).
TEST_F(CliRun, SameScenarioTwiceSameDigest) {
  const fs::path again = *scratch_ / "again";
  const Result r = dragsim(tiny_run(again), *scratch_);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(digest_of(again), digest_of(*reference_));
}

// Results never depend on the thread count: 2 and 3 threads give the 1-thread digest exactly.
TEST_F(CliRun, ThreadCountDoesNotChangeDigest) {
  for (const char* n : {"2", "3"}) {
    const fs::path dir = *scratch_ / (std::string("threads") + n);
    const Result r = dragsim(tiny_run(dir, {"--threads", n}), *scratch_);
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(summary_of(dir).at("threads").get<int>(), std::stoi(n));
    EXPECT_EQ(digest_of(dir), digest_of(*reference_)) << n << " threads";
  }
}

// A different seed is a different packing: the digest does detect a changed state.
TEST_F(CliRun, DifferentSeedDifferentDigest) {
  const fs::path dir = *scratch_ / "seed2";
  const Result r = dragsim(tiny_run(dir, {"--set", "run.seed=2"}), *scratch_);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(digest_of(dir), digest_of(*reference_));
}

// An existing output directory is refused (exit 2, naming it) unless --force is given.
TEST_F(CliRun, ExistingOutputDirNeedsForce) {
  const fs::path dir = *scratch_ / "existing";
  fs::create_directories(dir);
  const Result refused = dragsim(tiny_run(dir), *scratch_);
  EXPECT_EQ(refused.code, 2);
  EXPECT_CONTAINS(refused.err, dir.string());
  EXPECT_CONTAINS(refused.err, "--force");
  EXPECT_FALSE(fs::exists(dir / "summary.json"));
  const Result forced = dragsim(tiny_run(dir, {"--force"}), *scratch_);
  EXPECT_EQ(forced.code, 0) << forced.err;
  EXPECT_EQ(digest_of(dir), digest_of(*reference_));
}

// Bad input fails fast with exit 2; this fixture gives each test its own scratch directory.
class CliErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "dragsim_cli_err_XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    scratch = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(scratch, ec);
  }
  fs::path scratch;
};

// An unknown --set key exits 2, names the key on stderr, and creates no output directory.
TEST_F(CliErrors, UnknownSetKey) {
  const fs::path dir = scratch / "out";
  const Result r = dragsim(tiny_run(dir, {"--set", "grains.phii=0.7"}), scratch);
  EXPECT_EQ(r.code, 2);
  EXPECT_CONTAINS(r.err, "grains.phii");
  EXPECT_FALSE(fs::exists(dir));
}

// An impossible --set value exits 2 naming the key.
TEST_F(CliErrors, ImpossibleSetValue) {
  const Result r = dragsim(tiny_run(scratch / "out", {"--set", "run.dt=-1"}), scratch);
  EXPECT_EQ(r.code, 2);
  EXPECT_CONTAINS(r.err, "run.dt");
}

// A missing scenario file exits 2 naming it.
TEST_F(CliErrors, MissingScenarioFile) {
  const Result r = dragsim({"run", "/nonexistent/x.toml", "--out", (scratch / "out").string()}, scratch);
  EXPECT_EQ(r.code, 2);
  EXPECT_CONTAINS(r.err, "/nonexistent/x.toml");
}

// Usage errors exit 2: an unknown option, a missing --out, no subcommand.
TEST_F(CliErrors, UsageErrors) {
  EXPECT_EQ(dragsim(tiny_run(scratch / "a", {"--bogus"}), scratch).code, 2);
  EXPECT_EQ(dragsim({"run", kDemo}, scratch).code, 2);
  EXPECT_EQ(dragsim({}, scratch).code, 2);
  EXPECT_EQ(dragsim({"frobnicate"}, scratch).code, 2);
}

// Out-of-range counts name the option and the bound, not CLI11's 300-digit double range.
TEST_F(CliErrors, CountsOutOfRangeSayTheBound) {
  const Result steps = dragsim({"run", kDemo, "--out", (scratch / "a").string(), "--steps", "-5"}, scratch);
  EXPECT_EQ(steps.code, 2);
  EXPECT_CONTAINS(steps.err, "--steps: must be >= 0 (got -5)");
  const Result threads = dragsim({"run", kDemo, "--out", (scratch / "a").string(), "--threads", "0"}, scratch);
  EXPECT_EQ(threads.code, 2);
  EXPECT_CONTAINS(threads.err, "--threads: must be >= 1 (got 0)");
  const Result step = dragsim({"replay", scratch.string(), "--step", "-1", "--out", "x.h5"}, scratch);
  EXPECT_EQ(step.code, 2);
  EXPECT_CONTAINS(step.err, "--step: must be >= 0 (got -1)");
  const Result fraction = dragsim({"replay", scratch.string(), "--step", "1.5", "--out", "x.h5"}, scratch);
  EXPECT_EQ(fraction.code, 2);
  EXPECT_CONTAINS(fraction.err, "--step: must be a whole number (got 1.5)");
  for (const Result* r : {&steps, &threads, &step, &fraction}) EXPECT_EQ(r->err.find("179769"), std::string::npos) << r->err;
}

// `dragsim run --help` exits 0 and documents --initial.
TEST_F(CliErrors, RunHelpMentionsInitial) {
  const Result r = dragsim({"run", "--help"}, scratch);
  EXPECT_EQ(r.code, 0);
  EXPECT_CONTAINS(r.out + r.err, "--initial");
}

// An unreachable phi ends the packing with exit 2 and a message about jamming, fast: the
// FIRE budget is 20000 iterations, so 15 s is far above the expected ~1 s (slack for CI load).
TEST_F(CliErrors, UnreachablePhiReportsJamming) {
  const Result r = dragsim(
      tiny_run(scratch / "out", {"--set", "grains.phi=0.89", "--set", "packing.max_iterations=20000"}), scratch);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_CONTAINS(r.err, "jamming");
  EXPECT_LT(r.seconds, 15.0);
}

// An output directory that cannot be created exits 2 naming it: under /proc, and under a regular file.
TEST_F(CliErrors, UnwritableOutputDir) {
  const std::string proc_dir = "/proc/dragsim_no_such_dir/out";
  const Result a = dragsim(tiny_run(proc_dir), scratch);
  EXPECT_EQ(a.code, 2) << a.err;
  EXPECT_CONTAINS(a.err, proc_dir);
  std::ofstream(scratch / "plainfile") << "x\n";
  const std::string under_file = (scratch / "plainfile" / "out").string();
  const Result b = dragsim(tiny_run(under_file), scratch);
  EXPECT_EQ(b.code, 2) << b.err;
  EXPECT_CONTAINS(b.err, under_file);
}

// A time step far beyond the contact time blows the state up: a run-time failure, exit 1.
TEST_F(CliErrors, BlowUpExitsOne) {
  const Result r = dragsim(tiny_run(scratch / "out", {"--set", "run.dt=5"}), scratch);
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_CONTAINS(r.err, "blew up");
}

// `dragsim resolve` prints a complete scenario that applies the --set overrides.
TEST_F(CliErrors, ResolvePrintsOverrides) {
  const Result r = dragsim({"resolve", kDemo, "--set", "contact.restitution=0.92", "--set", "box.lx=31"}, scratch);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_CONTAINS(r.out, "\nrestitution = 0.92");
  EXPECT_CONTAINS(r.out, "\nlx = 31.0");
  EXPECT_CONTAINS(r.out, "# eta_n = ");  // derived, written as a comment only
  EXPECT_EQ(dragsim({"resolve", kDemo, "--set", "box.nope=1"}, scratch).code, 2);
}

using CliVelocityDrive = CliErrors;

// Under a velocity drive the speed is prescribed: the steady window is cut on the drag
// series (its start-up transient is real), the summary says so, V_mean is V exactly, and
// the momentum balance counts the drive's force as the external one. With frictionless
// grains and walls and no plate nothing takes x-momentum out of the bed, so the balance
// must say there is no steady state (it said "ok" with every force 0 before).
TEST_F(CliVelocityDrive, WindowFromTheDragAndTheDriveInTheMomentumBalance) {
  const fs::path dir = scratch / "v";
  const Result r = dragsim({"run", kDemo, "--out", dir.string(), "--quiet", "--steps", "3000", "--set", "box.lx=40",
                            "--set", "box.ly=30", "--set", "tracer.diameter=6", "--set", "tracer.drive=velocity",
                            "--set", "tracer.velocity=0.15", "--set", "tracer.rotation=fixed", "--set",
                            "grains.mu_s=0", "--set", "walls.mu_s=0"},
                           scratch);
  ASSERT_EQ(r.code, 0) << r.err;
  const Json s = summary_of(dir);
  const Json& t = s.at("tracer");
  EXPECT_EQ(t.at("drive").get<std::string>(), "velocity");
  EXPECT_NEAR(t.at("V_mean").get<double>(), 0.15, 1e-13);  // every sample is V; only the sum rounds
  EXPECT_EQ(t.at("steady_window").at("series").get<std::string>(), "drag force (fx_contact)");
  EXPECT_GT(t.at("steady_window").at("first_step").get<long>(), 0) << "the drag's start-up transient is cut";
  const double drag = t.at("F_drag_mean").get<double>();
  EXPECT_GT(drag, 0.0);
  const Json& mb = s.at("momentum_balance");
  EXPECT_DOUBLE_EQ(mb.at("F_ex").get<double>(), -drag);  // the drive's mean force, along -x
  EXPECT_EQ(mb.at("flag").get<std::string>().rfind("F_ex exceeds", 0), 0u) << mb.at("flag");
  // The same run driven by force keeps its window on the speed.
  const fs::path f = scratch / "f";
  ASSERT_EQ(dragsim(tiny_run(f), scratch).code, 0);
  EXPECT_EQ(summary_of(f).at("tracer").at("steady_window").at("series").get<std::string>(), "tracer speed (-vx)");
  EXPECT_EQ(summary_of(f).at("tracer").at("drive").get<std::string>(), "force");
}

}  // namespace
