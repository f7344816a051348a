// Run-directory promises through the real command line (ARCHITECTURE.md P1, P2, Replay):
// split runs equal unbroken ones, output never changes the trajectory, replay rebuilds any
// step exactly, audit finds divergence, and interrupted or killed runs resume exactly.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "checkpoint/restore.hpp"
#include "checkpoint/run_directory.hpp"
#include "engine/simulation.hpp"
#include "replay/event_stream.hpp"
#include "checkpoint/scenario.hpp"
#include "tools/src/scene_setup.hpp"

#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::kDemo;
using dragsim_test::output_of;
using dragsim_test::sh;
using dragsim_test::slurp;

namespace fs = std::filesystem;
using namespace dragsim;

namespace {

// The CI restart scene: ~800 grains, a D = 6 tracer, frictional, plate friction, a thin
// skin so that list rebuilds fall inside short runs.
const std::vector<std::string> kScene = {"box.lx=40", "box.ly=30", "tracer.diameter=6", "tracer.force=1", "plate.mu=1e-3",
                                         "run.skin=0.1", "output.checkpoint_every=500", "output.digest_every=100"};

std::string sets(const std::vector<std::string>& extra = {}) {
  std::string s;
  for (const auto& o : kScene) s += " --set " + o;
  for (const auto& o : extra) s += " --set " + o;
  return s;
}

std::string digest_of(const fs::path& dir) {
  std::ifstream in(dir / "summary.json");
  return nlohmann::json::parse(in).at("state_digest").get<std::string>();
}

std::map<long, std::uint64_t> checkpoint_digests(const fs::path& dir) {
  std::map<long, std::uint64_t> d;
  for (const auto& e : fs::directory_iterator(dir / "checkpoints")) {
    if (e.path().extension() != ".h5") continue;
    const CheckpointMeta m = read_checkpoint_meta(e.path().string());
    d[m.step] = m.state_digest;
  }
  return d;
}

// Events as comparable text (bitwise: doubles printed as hex floats).
std::vector<std::string> events_of(const fs::path& dir) {
  const StreamContents s = read_event_stream((dir / "events/events.dse").string());
  EXPECT_EQ(s.tail, StreamTail::clean) << s.problem;
  std::vector<std::string> out;
  char buf[512];
  for (const Event& e : s.events) {
    if (auto b = std::get_if<ContactBegin>(&e)) std::snprintf(buf, sizeof buf, "B %ld %u %u", (long)b->step, b->first, b->second);
    else if (auto c = std::get_if<ContactEnd>(&e)) std::snprintf(buf, sizeof buf, "E %ld %u %u", (long)c->step, c->first, c->second);
    else if (auto t = std::get_if<TracerSampleEvent>(&e))
      std::snprintf(buf, sizeof buf, "T %ld %a %a %a %a", (long)t->step, t->x, t->vx, t->fx_contact, t->omega);
    else if (auto d = std::get_if<DigestEvent>(&e)) std::snprintf(buf, sizeof buf, "D %ld %llx", (long)d->step, (unsigned long long)d->digest);
    else std::snprintf(buf, sizeof buf, "F %ld", (long)std::get<ForceChainFrame>(e).step);
    out.push_back(buf);
  }
  return out;
}

class Restart : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = dragsim_test::fresh_dir("restart");
    ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + (root_ / "whole").string() + " --quiet --steps 3000" + sets()), 0);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static fs::path whole() { return root_ / "whole"; }
  static fs::path root_;
};
fs::path Restart::root_;

// The split points the promise names, found on the same scene with the engine itself.
struct SplitPoints { long rebuild = -1, quiet = -1, creation = -1, breaking = -1; };
SplitPoints find_split_points() {
  Scenario s = Scenario::from_file(kDemo);
  for (const auto& o : kScene) s.apply_override(o);
  SceneSetup setup = build_scene(s, "");
  Simulation sim(s.model(), std::move(setup.bodies), setup.has_tracer, 1);
  SplitPoints p;
  long rebuilds = sim.contacts().rebuild_count(), touching = sim.touching_pairs();
  for (long k = 1; k < 2900; ++k) {
    sim.step();
    const long r = sim.contacts().rebuild_count(), t = sim.touching_pairs();
    if (k > 100 && k % 500 != 0) {  // not on a checkpoint step, so the split really adds one
      if (p.rebuild < 0 && r > rebuilds) p.rebuild = k;
      if (p.quiet < 0 && r == rebuilds && p.rebuild > 0 && k > p.rebuild + 3) p.quiet = k;
      if (p.creation < 0 && t > touching) p.creation = k;
      if (p.breaking < 0 && t < touching) p.breaking = k;
    }
    rebuilds = r;
    touching = t;
  }
  return p;
}

}  // namespace

// P1 through the CLI: `run --steps k` then `resume --steps N` equals `run --steps N`: the
// final digest, every checkpoint digest they share, tracer.csv byte for byte, and the event
// sequence, at a rebuild step, between rebuilds, at a contact creation and a contact break.
TEST_F(Restart, SplitRunEqualsUnbrokenRunAtFourKindsOfStep) {
  const SplitPoints p = find_split_points();
  ASSERT_GT(p.rebuild, 0);
  ASSERT_GT(p.quiet, 0);
  ASSERT_GT(p.creation, 0);
  ASSERT_GT(p.breaking, 0);
  const auto whole_ckpts = checkpoint_digests(whole());
  const auto whole_events = events_of(whole());
  const std::string whole_tracer = slurp(whole() / "tracer.csv");
  for (long k : {p.rebuild, p.quiet, p.creation, p.breaking}) {
    const fs::path dir = root_ / ("split_" + std::to_string(k));
    ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + dir.string() + " --quiet --steps " + std::to_string(k) + sets()), 0);
    ASSERT_EQ(sh(kBinary + " resume " + dir.string() + " --quiet --steps 3000 --threads 2"), 0);
    EXPECT_EQ(digest_of(dir), digest_of(whole())) << "split at " << k;
    for (const auto& [step, d] : checkpoint_digests(dir)) {
      if (whole_ckpts.count(step)) {
        EXPECT_EQ(d, whole_ckpts.at(step)) << "checkpoint " << step << ", split at " << k;
      }
    }
    EXPECT_EQ(checkpoint_digests(dir).count(k), 1u) << "the split leaves its own checkpoint";
    EXPECT_EQ(slurp(dir / "tracer.csv"), whole_tracer) << "split at " << k;
    EXPECT_EQ(events_of(dir), whole_events) << "split at " << k;
  }
}

// P2: writing events and checkpoints (or not, or more often) never changes the trajectory.
TEST_F(Restart, OutputNeverChangesTheTrajectory) {
  const fs::path quiet = root_ / "no_output";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + quiet.string() + " --quiet --steps 3000" +
               sets({"output.events=false", "output.checkpoint_every=100000"})),
            0);
  EXPECT_EQ(digest_of(quiet), digest_of(whole()));
  const fs::path busy = root_ / "busy_output";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + busy.string() + " --quiet --steps 3000" +
               sets({"output.checkpoint_every=37", "output.force_chain_every=50", "output.digest_every=1"})),
            0);
  EXPECT_EQ(digest_of(busy), digest_of(whole()));
}

// The run driver advances in stretches between the steps it stops at (stability checks,
// digests, chains, checkpoints) and writes each stretch's events afterwards: the contact
// changes from the engine's per-step lists, and the tracer samples it took inside the
// stretch. The whole stream must be, in order, what an engine stepped one complete step at
// a time gives: each step's contact changes, then its sample (every 10 steps) bit for bit,
// its digest (every 100) and its chain frame (every 70, at steps a stretch ends on without
// completing its kick). A sample out of place among the events fails it.
TEST_F(Restart, EventStreamIsTheEngineStepByStep) {
  const fs::path dir = root_ / "two_threads_chains";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + dir.string() + " --quiet --steps 1200 --threads 2" +
               sets({"output.force_chain_every=70"})),
            0);
  std::vector<std::string> logged, chains;
  for (const std::string& e : events_of(dir)) {
    if (e.rfind("F ", 0) == 0) chains.push_back(e.substr(2));
    if (e.rfind("B 0 ", 0) != 0 && e.rfind("T 0 ", 0) != 0 && e.rfind("D 0 ", 0) != 0 && e != "F 0")
      logged.push_back(e);  // the start's events aside
  }
  Scenario s = Scenario::from_file(kDemo);
  for (const auto& o : kScene) s.apply_override(o);
  s.apply_override("output.force_chain_every=70");
  SceneSetup setup = build_scene(s, "");
  Simulation sim(s.model(), std::move(setup.bodies), setup.has_tracer, 1);
  const long sample_every = s.integer("output.sample_every"), digest_every = s.integer("output.digest_every");
  ASSERT_EQ(100 % sample_every, 0) << "the samples inside an advance need steps between the stability checks";
  std::vector<std::string> expected, expected_chains = {"0"};  // a fresh run logs its start frame
  std::vector<ContactChange> changes;
  long contact_changes = 0;
  char buf[512];
  for (long k = 1; k <= 1200; ++k) {
    sim.step();
    sim.contact_changes(changes);
    for (const ContactChange& c : changes) {
      std::snprintf(buf, sizeof buf, "%s %ld %u %u", c.begin ? "B" : "E", k, c.first, c.second);
      expected.push_back(buf);
    }
    contact_changes += static_cast<long>(changes.size());
    if (k % sample_every == 0) {
      const StepSample t = sim.sample();
      std::snprintf(buf, sizeof buf, "T %ld %a %a %a %a", k, t.x, t.vx, t.forces.tracer_contact_x, t.omega);
      expected.push_back(buf);
    }
    if (k % digest_every == 0) {
      std::snprintf(buf, sizeof buf, "D %ld %llx", k, (unsigned long long)sim.state_digest());
      expected.push_back(buf);
    }
    if (k % 70 == 0) {
      expected.push_back("F " + std::to_string(k));
      expected_chains.push_back(std::to_string(k));
    }
  }
  EXPECT_GT(contact_changes, 30);  // contacts made and broken along the way
  EXPECT_EQ(logged, expected);
  EXPECT_EQ(chains, expected_chains);
  // tracer.csv holds the same samples: one row per sample step after the start's.
  std::ifstream csv(dir / "tracer.csv");
  std::string line;
  long rows = 0;
  while (std::getline(csv, line)) ++rows;
  EXPECT_EQ(rows, 1 + 1 + 1200 / sample_every);  // the header and the start's row too
}

// OpenMP may start fewer threads than asked for (OMP_THREAD_LIMIT, OMP_DYNAMIC): the
// engine then shares the bodies equally among those it got, and the run, its events
// included, is bitwise the one-thread run.
TEST_F(Restart, FewerThreadsThanAskedForGiveTheSameRun) {
  const fs::path dir = root_ / "thread_limit";
  ASSERT_EQ(sh("OMP_THREAD_LIMIT=2 " + kBinary + " run " + kDemo + " --out " + dir.string() +
               " --quiet --steps 3000 --threads 3" + sets()),
            0);
  EXPECT_EQ(digest_of(dir), digest_of(whole()));
  EXPECT_EQ(events_of(dir), events_of(whole()));
}

// Replay: the state rebuilt at any step equals the live state there (the live run logged
// its digest at every step in the busy-output run).
TEST_F(Restart, ReplayRebuildsTheLiveStateBitwise) {
  const fs::path live = root_ / "every_digest";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + live.string() + " --quiet --steps 3000" +
               sets({"output.digest_every=1"})),
            0);
  std::map<long, std::uint64_t> logged;
  for (const Event& e : read_event_stream((live / "events/events.dse").string()).events)
    if (auto d = std::get_if<DigestEvent>(&e)) logged[d->step] = d->digest;
  for (long k : {0L, 1L, 499L, 500L, 777L, 2999L}) {
    const fs::path out = root_ / ("replay_" + std::to_string(k) + ".h5");
    ASSERT_EQ(sh(kBinary + " replay " + live.string() + " --step " + std::to_string(k) + " --out " + out.string()), 0);
    const Checkpoint c = read_checkpoint(out.string());
    EXPECT_EQ(c.meta.step, k);
    EXPECT_EQ(c.meta.state_digest, logged.at(k)) << "step " << k;
  }
}

// Audit: a clean run passes. A checkpoint whose stored scenario was altered (eta_n moved
// in the 7th digit, state and digest untouched) re-runs differently: the first logged
// digest after it is named, with its interval. A checkpoint altered consistently (one
// velocity nudged by an ulp, digest updated) is caught at the end of the interval before
// it. A checkpoint from another build is named as such.
TEST_F(Restart, AuditPassesCleanRunsAndNamesTheFirstDivergingStep) {
  int code = -1;
  const std::string ok = output_of(kBinary + " audit " + whole().string(), &code);
  EXPECT_EQ(code, 0) << ok;
  EXPECT_NE(ok.find("OK"), std::string::npos);

  const fs::path tampered = root_ / "tampered";
  fs::copy(whole(), tampered, fs::copy_options::recursive);
  const fs::path first = tampered / "checkpoints/step_000000000000.h5";
  const Checkpoint original = read_checkpoint(first.string());
  Checkpoint c = original;
  const auto at = c.meta.scenario_toml.find("eta_n = 0.75");
  ASSERT_NE(at, std::string::npos);
  c.meta.scenario_toml.replace(at, 12, "eta_n = 0.7500001");
  write_checkpoint(first.string(), c.state, c.meta);
  std::string bad = output_of(kBinary + " audit " + tampered.string(), &code);
  EXPECT_EQ(code, 1) << bad;
  EXPECT_NE(bad.find("DIVERGED at step 100 in interval [0, 500]"), std::string::npos) << bad;
  write_checkpoint(first.string(), original.state, original.meta);

  const fs::path victim = tampered / "checkpoints/step_000000000500.h5";
  c = read_checkpoint(victim.string());
  c.state.bodies.vx[7] = std::nextafter(c.state.bodies.vx[7], 1.0);
  Scenario s;
  s.apply_text(c.meta.scenario_toml, "stored");
  c.meta.state_digest = Simulation::restore(s.model(), c.state, c.meta.has_tracer).state_digest();
  write_checkpoint(victim.string(), c.state, c.meta);
  bad = output_of(kBinary + " audit " + tampered.string(), &code);
  EXPECT_EQ(code, 1) << bad;
  EXPECT_NE(bad.find("DIVERGED at step 500"), std::string::npos) << bad;

  c.meta.fingerprint = "dragsim-ckpt v1; big-endian; some other compiler";
  write_checkpoint(victim.string(), c.state, c.meta);
  const std::string foreign = output_of(kBinary + " audit " + tampered.string(), &code);
  EXPECT_EQ(code, 2) << foreign;
  EXPECT_NE(foreign.find("cannot replay it bitwise"), std::string::npos) << foreign;
}

// A damaged newest checkpoint is named and skipped; resume continues from the previous
// one and still reaches the unbroken run's digest.
TEST_F(Restart, ResumeSkipsADamagedCheckpoint) {
  const fs::path dir = root_ / "damaged";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + dir.string() + " --quiet --steps 2200" + sets()), 0);
  {
    std::fstream f(dir / "checkpoints/step_000000002200.h5", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(4000);
    f.put('\x5a');
  }
  int code = -1;
  const std::string inspect = output_of(kBinary + " inspect " + (dir / "checkpoints/step_000000002200.h5").string(), &code);
  EXPECT_EQ(code, 2) << inspect;
  // audit refuses (exit 2) before re-running anything, naming the damaged file.
  const std::string audit = output_of(kBinary + " audit " + dir.string(), &code);
  EXPECT_EQ(code, 2) << audit;
  EXPECT_NE(audit.find("checkpoint " + (dir / "checkpoints/step_000000002200.h5").string() + " is damaged"),
            std::string::npos)
      << audit;
  const std::string out = output_of(kBinary + " resume " + dir.string() + " --steps 3000", &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_NE(out.find("skipping checkpoint"), std::string::npos) << out;
  EXPECT_NE(out.find("the file is damaged"), std::string::npos) << out;
  EXPECT_NE(out.find("step 2000"), std::string::npos) << out;
  EXPECT_EQ(digest_of(dir), digest_of(whole()));
  EXPECT_EQ(events_of(dir), events_of(whole()));
}

// A corrupt (not truncated) event-stream tail past the last checkpoint: a byte flipped in
// the stream's last frame, as a crash during a write may leave. inspect reports CORRUPT
// (exit 1); resume cuts the stream back to the checkpoint's offset and reaches the unbroken
// run's event sequence and digest.
TEST_F(Restart, ResumeOverACorruptEventStreamTail) {
  const fs::path dir = root_ / "corrupt_tail";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + dir.string() + " --quiet --steps 2200" + sets()), 0);
  fs::remove(dir / "checkpoints/step_000000002200.h5");  // the last checkpoint is now 2000
  const fs::path stream = dir / "events/events.dse";
  const StreamContents before = read_event_stream(stream.string());
  ASSERT_EQ(before.tail, StreamTail::clean);
  ASSERT_GE(before.frame_ends.size(), 2u);
  const std::uint64_t last_frame = before.frame_ends[before.frame_ends.size() - 2];
  const std::uint64_t at_2000 = read_checkpoint((dir / "checkpoints/step_000000002000.h5").string()).meta.events_offset;
  ASSERT_LT(at_2000, before.file_bytes);
  {
    std::fstream f(stream, std::ios::in | std::ios::out | std::ios::binary);
    const std::uint64_t victim = std::max(last_frame, at_2000) + (before.file_bytes - std::max(last_frame, at_2000)) / 2;
    f.seekg(static_cast<std::streamoff>(victim));
    const char c = static_cast<char>(f.get());
    f.seekp(static_cast<std::streamoff>(victim));
    f.put(static_cast<char>(c ^ 0x5a));
  }
  ASSERT_EQ(read_event_stream(stream.string()).tail, StreamTail::corrupt);
  int code = -1;
  const std::string inspect = output_of(kBinary + " inspect " + stream.string(), &code);
  EXPECT_EQ(code, 1) << inspect;
  EXPECT_NE(inspect.find("CORRUPT"), std::string::npos) << inspect;
  const std::string out = output_of(kBinary + " resume " + dir.string() + " --quiet --steps 3000", &code);
  ASSERT_EQ(code, 0) << out;
  EXPECT_EQ(read_event_stream(stream.string()).tail, StreamTail::clean);
  EXPECT_EQ(digest_of(dir), digest_of(whole()));
  EXPECT_EQ(events_of(dir), events_of(whole()));
}

// A run from before the XXH64 state digest (its fingerprint has no digest function): resume
// cannot check its digests and says so, naming branch as the way on; inspect says the same.
// A resume that changes threads rewrites scenario.toml, so the summary's scenario_xxh64 is
// still the hash of DIR/scenario.toml.
TEST_F(Restart, OlderDigestFilesAreNamedAndResumedScenariosKeepTheirHash) {
  const fs::path old = root_ / "older_digest";
  fs::copy(whole(), old, fs::copy_options::recursive);
  for (const auto& [step, path] : RunDirectory(old).list_checkpoints()) {
    Checkpoint c = read_checkpoint(path.string());
    const std::string tag = "; state-digest xxh64";
    ASSERT_NE(c.meta.fingerprint.find(tag), std::string::npos);
    c.meta.fingerprint.erase(c.meta.fingerprint.find(tag), tag.size());
    write_checkpoint(path.string(), c.state, c.meta);
  }
  fs::remove(old / "summary.json");
  int code = -1;
  std::string out = output_of(kBinary + " resume " + old.string() + " --quiet", &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_NE(out.find("predates the XXH64 state digest"), std::string::npos) << out;
  EXPECT_NE(out.find("dragsim branch"), std::string::npos) << out;
  out = output_of(kBinary + " inspect " + (old / "checkpoints/step_000000000500.h5").string(), &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_NE(out.find("the earlier state-digest function"), std::string::npos) << out;

  const fs::path split = root_ / "resumed_threads";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + split.string() + " --quiet --steps 1000" + sets()), 0);
  out = output_of(kBinary + " resume " + split.string() + " --quiet --steps 1500 --threads 2", &code);
  ASSERT_EQ(code, 0) << out;
  const nlohmann::json summary = nlohmann::json::parse(slurp(split / "summary.json"));
  EXPECT_EQ(summary.at("provenance").at("scenario_xxh64").get<std::string>(), text_digest(slurp(split / "scenario.toml")));
  EXPECT_NE(slurp(split / "scenario.toml").find("threads = 2"), std::string::npos);
}

// Finished runs and empty runs: resume on a finished run exits 0 and says so; with no
// checkpoint at all it starts again from step 0 and says so.
TEST_F(Restart, ResumeOnFinishedRunAndWithoutCheckpoints) {
  int code = -1;
  const fs::path dir = root_ / "finished";
  fs::copy(whole(), dir, fs::copy_options::recursive);
  std::string out = output_of(kBinary + " resume " + dir.string(), &code);
  EXPECT_EQ(code, 0);
  EXPECT_NE(out.find("already finished"), std::string::npos) << out;
  fs::remove_all(dir / "checkpoints");
  out = output_of(kBinary + " resume " + dir.string() + " --quiet", &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_NE(out.find("starting again from step 0"), std::string::npos) << out;
  EXPECT_EQ(digest_of(dir), digest_of(whole()));
  EXPECT_EQ(slurp(dir / "tracer.csv"), slurp(whole() / "tracer.csv"));
  EXPECT_EQ(events_of(dir), events_of(whole()));
}

// SIGINT and SIGTERM finish the steps under way, write a checkpoint at the step they stop at
// and exit 1 with a message (or, arriving after the last step, let the run finish: they never
// kill it); SIGKILL at random moments loses at most what followed the last checkpoint.
// Either way resume reaches the unbroken run's digest. The strikes are timed from the
// unbroken run's own duration (under a second here), so that at least 7 of the 10 kills and
// one of the two stop signals land mid-run on any machine, or the test proves nothing.
TEST_F(Restart, InterruptedAndKilledRunsResumeExactly) {
  const fs::path ref = root_ / "long_whole";
  const std::string longer = " --steps 30000";
  const auto started = std::chrono::steady_clock::now();
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + ref.string() + " --quiet" + longer + sets()), 0);
  const auto run_ms = std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - started).count();
  const int kill_window_ms = std::max(1, static_cast<int>(0.6 * static_cast<double>(run_ms)));
  int stops_mid_run = 0;
  // One SIGINT, then SIGKILLs at seeded random moments (seed fixed so failures repeat).
  std::srand(20261212);
  std::vector<int> strikes = {SIGINT, SIGTERM};
  int kills_mid_run = 0;
  for (int k = 0; k < 10; ++k) strikes.push_back(SIGKILL);
  for (int signal_number : strikes) {
    const fs::path dir = root_ / ("signal_" + std::to_string(signal_number) + "_" + std::to_string(std::rand() % 1000));
    const pid_t pid = fork();
    if (pid == 0) {
      const std::string args = kBinary + " run " + kDemo + " --out " + dir.string() + " --quiet" + longer + sets();
      execl("/bin/sh", "sh", "-c", ("exec " + args + " >/dev/null 2>&1").c_str(), nullptr);
      _exit(127);
    }
    // Wait until the run is stepping (its first periodic checkpoint exists), then strike.
    for (int k = 0; k < 400 && !fs::exists(dir / "checkpoints/step_000000000500.h5"); ++k)
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    // A stop signal at once (the run has most of its steps ahead); a kill anywhere in the
    // first 60% of the run's time.
    const int delay_ms = std::rand() % kill_window_ms;
    if (signal_number == SIGKILL) std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    kill(pid, signal_number);
    int status = 0;
    waitpid(pid, &status, 0);
    if (signal_number != SIGKILL) {
      ASSERT_TRUE(WIFEXITED(status)) << "signal " << signal_number << " killed the run instead of stopping it";
      if (WEXITSTATUS(status) == 0) {
        // It came after the last step: the run finished, and must be whole (checked below).
        EXPECT_NE(slurp(dir / "log.txt").find("done: step 30000"), std::string::npos);
      } else {
        ++stops_mid_run;
        EXPECT_EQ(WEXITSTATUS(status), 1);
        const std::string log = slurp(dir / "log.txt");
        const std::string said = "interrupted by signal " + std::to_string(signal_number) + " at step ";
        const std::size_t at = log.find(said);
        ASSERT_NE(at, std::string::npos) << log;
        const long stopped = std::stol(log.substr(at + said.size()));
        EXPECT_TRUE(fs::exists(RunDirectory(dir).checkpoint(stopped))) << "no checkpoint at the interrupted step " << stopped;
        EXPECT_LT(stopped, 30000);
      }
    } else if (WIFSIGNALED(status)) {
      ++kills_mid_run;
    } else {
      // The run finished before the strike (a fast machine): it must still be whole.
      ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    }
    int code = -1;
    const std::string out = output_of(kBinary + " resume " + dir.string() + " --quiet", &code);
    ASSERT_EQ(code, 0) << out;
    EXPECT_EQ(digest_of(dir), digest_of(ref)) << "signal " << signal_number;
    EXPECT_EQ(slurp(dir / "tracer.csv"), slurp(ref / "tracer.csv")) << "signal " << signal_number;
    EXPECT_EQ(events_of(dir), events_of(ref)) << "signal " << signal_number;
  }
  EXPECT_GE(kills_mid_run, 7) << "too few SIGKILLs landed while the run was stepping";
  EXPECT_GE(stops_mid_run, 1) << "no SIGINT or SIGTERM landed while the run was stepping";
}

// A full disk ends the run with a message that names the problem (exit 1), and the last
// good checkpoint stays readable. Needs a small tmpfs (root); skipped with a notice if not.
TEST_F(Restart, FullDiskFailsCleanlyAndKeepsTheLastCheckpoint) {
  const fs::path mnt = root_ / "tiny_disk";
  fs::create_directories(mnt);
  if (mount("tmpfs", mnt.c_str(), "tmpfs", 0, "size=400k") != 0)
    GTEST_SKIP() << "cannot mount a small tmpfs here (needs root): full-disk test skipped";
  int code = -1;
  const std::string out = output_of(kBinary + " run " + kDemo + " --out " + (mnt / "run").string() +
                                        " --quiet --steps 3000" + sets({"output.checkpoint_every=100"}),
                                    &code);
  EXPECT_EQ(code, 1) << out;
  EXPECT_NE(out.find("No space left on device"), std::string::npos) << out;
  int readable = 0;
  for (const auto& e : fs::directory_iterator(mnt / "run/checkpoints")) {
    EXPECT_EQ(e.path().extension(), ".h5") << "no temporary file may be left: " << e.path();
    read_checkpoint(e.path().string());  // throws if damaged
    ++readable;
  }
  EXPECT_GT(readable, 0);
  umount(mnt.c_str());
}

// A branch from any checkpoint with new physics: a packing-only run (--steps 0) serves as
// the branch point; switching friction off leaves no stale springs, so the branch itself
// resumes and audits; its stream opens with every contact of its first state.
TEST_F(Restart, BranchFromAPackingSwitchingFrictionOffResumesAndAudits) {
  const fs::path pack = root_ / "packing_only";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + pack.string() + " --quiet --steps 0" + sets()), 0);
  ASSERT_TRUE(fs::exists(pack / "checkpoints/step_000000000000.h5"));
  // A frictional run to step 1000, then a frictionless branch from it.
  const fs::path base = root_ / "frictional_base";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + base.string() + " --quiet --steps 1000" + sets()), 0);
  const fs::path branch = root_ / "frictionless_branch";
  int code = -1;
  std::string out = output_of(kBinary + " branch " + (base / "checkpoints/step_000000001000.h5").string() + " --out " +
                                  branch.string() + " --quiet --steps 1200 --set grains.mu_s=0 --set output.force_chain_every=100",
                              &code);
  ASSERT_EQ(code, 0) << out;
  std::ifstream in(branch / "summary.json");
  const auto summary = nlohmann::json::parse(in);
  EXPECT_EQ(summary.at("branched_from").at("step").get<long>(), 1000);
  EXPECT_EQ(summary.at("steps").get<long>(), 2200);
  out = output_of(kBinary + " audit " + branch.string(), &code);
  EXPECT_EQ(code, 0) << out;
  const fs::path split = root_ / "frictionless_branch_split";
  fs::copy(branch, split, fs::copy_options::recursive);
  fs::remove(split / "checkpoints/step_000000002200.h5");
  out = output_of(kBinary + " resume " + split.string() + " --quiet", &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_EQ(digest_of(split), digest_of(branch));
  // The stream opens with begins for every contact at step 1000, and no force-chain frame
  // at the restored (unstepped) start.
  const StreamContents s = read_event_stream((branch / "events/events.dse").string());
  long begins_at_start = 0, chains_at_start = 0;
  for (const Event& e : s.events) {
    if (auto b = std::get_if<ContactBegin>(&e)) begins_at_start += b->step == 1000;
    if (auto f = std::get_if<ForceChainFrame>(&e)) chains_at_start += f->step == 1000;
  }
  // Exactly one begin per contact of the branch state (pairs and walls), all at step 1000.
  {
    const std::string at = (base / "checkpoints/step_000000001000.h5").string();
    const Simulation restored = restore_simulation(read_checkpoint(at), 1, at);
    std::vector<ContactChange> contacts;
    restored.current_contacts(contacts);
    ASSERT_GT(contacts.size(), 100u);
    EXPECT_EQ(begins_at_start, static_cast<long>(contacts.size()));
  }
  EXPECT_EQ(chains_at_start, 0);
  // A branch may not change what the state fixes: the box, phi, the grain sizes, the tracer.
  for (const char* set : {"box.lx=50", "grains.phi=0.7", "grains.small_diameter=0.9", "grains.large_diameter=1.5",
                          "tracer.diameter=8"}) {
    out = output_of(kBinary + " branch " + (base / "checkpoints/step_000000001000.h5").string() + " --out " +
                        (root_ / "bad_branch").string() + " --set " + set,
                    &code);
    EXPECT_EQ(code, 2) << out;
    const std::string key = std::string(set).substr(0, std::string(set).find('='));
    EXPECT_NE(out.find("a branch cannot change " + key), std::string::npos) << out;
    EXPECT_FALSE(fs::exists(root_ / "bad_branch")) << set;
  }
}

// Resume keeps its checkpoint's physics: an edited DIR/scenario.toml that changes physics is
// refused naming the key; output settings may change. A run that reached its target but
// lost its summary gets one.
TEST_F(Restart, ResumeKeepsTheCheckpointPhysicsAndWritesAMissingSummary) {
  const fs::path dir = root_ / "edited";
  fs::copy(whole(), dir, fs::copy_options::recursive);
  fs::remove(dir / "checkpoints/step_000000003000.h5");
  const std::string original = slurp(dir / "scenario.toml");
  std::string edited = original;
  edited.replace(edited.find("eta_n = 0.75"), 12, "eta_n = 0.5");
  std::ofstream(dir / "scenario.toml") << edited;
  int code = -1;
  std::string out = output_of(kBinary + " resume " + dir.string(), &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_NE(out.find("contact.eta_n"), std::string::npos) << out;
  // The skin keys are speed knobs: a resume may change them, and the bits stay.
  std::string reskinned = original;
  ASSERT_NE(reskinned.find("adaptive_skin = true"), std::string::npos) << original;
  reskinned.replace(reskinned.find("adaptive_skin = true"), 20, "adaptive_skin = false");
  ASSERT_NE(reskinned.find("skin = 0.1 "), std::string::npos) << original;
  reskinned.replace(reskinned.find("skin = 0.1 "), 11, "skin = 0.3 ");
  std::ofstream(dir / "scenario.toml") << reskinned;
  out = output_of(kBinary + " resume " + dir.string() + " --quiet", &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_EQ(digest_of(dir), digest_of(whole()));
  fs::remove(dir / "checkpoints/step_000000003000.h5");
  std::ofstream(dir / "scenario.toml") << original;
  out = output_of(kBinary + " resume " + dir.string() + " --quiet", &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_EQ(digest_of(dir), digest_of(whole()));
  fs::remove(dir / "summary.json");
  out = output_of(kBinary + " resume " + dir.string(), &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_NE(out.find("has no summary"), std::string::npos) << out;
  EXPECT_EQ(digest_of(dir), digest_of(whole()));
}

// --force replaces a run directory, never another directory or the working one; --set
// with both eta_n and restitution is refused like a file that sets both.
TEST_F(Restart, ForceOnlyReplacesRunDirectoriesAndSetLayersAreChecked) {
  const fs::path other = root_ / "not_a_run";
  fs::create_directories(other);
  std::ofstream(other / "precious.txt") << "keep me";
  int code = -1;
  std::string out = output_of(kBinary + " run " + kDemo + " --out " + other.string() + " --force --steps 10" + sets(), &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_TRUE(fs::exists(other / "precious.txt"));
  out = output_of("cd " + other.string() + " && " + kBinary + " run " + kDemo + " --out . --force --steps 10" + sets(), &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_TRUE(fs::exists(other / "precious.txt"));
  out = output_of(kBinary + " run " + kDemo + " --out " + (root_ / "both").string() +
                      " --steps 10 --set contact.eta_n=0.5 --set contact.restitution=0.9" + sets(),
                  &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_NE(out.find("not both"), std::string::npos) << out;
}

// Second review's cases: nothing the user gave is ever destroyed or silently mistaken.
TEST_F(Restart, RefusalsThatProtectTheUsersData) {
  int code = -1;
  std::string out;
  // --force never deletes an input that lies inside the output directory.
  const fs::path dir = root_ / "inputs_inside";
  fs::copy(whole(), dir, fs::copy_options::recursive);
  ASSERT_EQ(sh(kBinary + " export " + dir.string() + " --step 1000 --out " + (dir / "pack.data").string()), 0);
  out = output_of(kBinary + " run " + kDemo + " --out " + dir.string() + " --force --initial " +
                      (dir / "pack.data").string() + sets(),
                  &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_TRUE(fs::exists(dir / "pack.data"));
  EXPECT_TRUE(fs::exists(dir / "checkpoints/step_000000003000.h5"));
  // A branch of a packing-only run needs a length.
  const fs::path pack = root_ / "packing_for_branch";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + pack.string() + " --quiet --steps 0" + sets()), 0);
  out = output_of(kBinary + " branch " + (pack / "checkpoints/step_000000000000.h5").string() + " --out " +
                      (root_ / "zero_branch").string(),
                  &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_NE(out.find("0 steps"), std::string::npos) << out;
  // Resume to a step below the run's progress, or replay past its end: refused.
  out = output_of(kBinary + " resume " + dir.string() + " --steps 1500", &code);
  EXPECT_EQ(code, 2) << out;
  out = output_of(kBinary + " replay " + dir.string() + " --step 3500 --out " + (root_ / "future.h5").string(), &code);
  EXPECT_EQ(code, 2) << out;
  // The event stream stays one stream: output.events may not change on resume.
  const fs::path toggled = root_ / "toggled";
  fs::copy(whole(), toggled, fs::copy_options::recursive);
  fs::remove(toggled / "checkpoints/step_000000003000.h5");
  std::string scenario = slurp(toggled / "scenario.toml");
  scenario.replace(scenario.find("events = true"), 13, "events = false");
  std::ofstream(toggled / "scenario.toml") << scenario;
  out = output_of(kBinary + " resume " + toggled.string(), &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_NE(out.find("output.events"), std::string::npos) << out;
  // Every checkpoint unusable: refuse to start over on top of them, and keep them all.
  const fs::path broken = root_ / "all_broken";
  fs::copy(whole(), broken, fs::copy_options::recursive);
  fs::remove(broken / "summary.json");
  long files = 0;
  for (const auto& e : fs::directory_iterator(broken / "checkpoints")) {
    std::fstream f(e.path(), std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(600);
    f.put('\x01');
    ++files;
  }
  const std::string tracer_before = slurp(broken / "tracer.csv");
  out = output_of(kBinary + " resume " + broken.string(), &code);
  EXPECT_EQ(code, 2) << out;
  EXPECT_NE(out.find("refusing to start the run over"), std::string::npos) << out;
  long after = 0;
  for (const auto& e : fs::directory_iterator(broken / "checkpoints")) after += e.path().extension() == ".h5";
  EXPECT_EQ(after, files);
  EXPECT_EQ(slurp(broken / "tracer.csv"), tracer_before);
}

// Paths are never handed to a shell: a run directory with shell syntax in its name is just
// a name (the chains PNG step used to run through system()).
TEST_F(Restart, PathsWithShellSyntaxAreOnlyNames) {
  const fs::path odd = root_ / "r 4;touch INJECTED;#";
  fs::copy(whole(), odd, fs::copy_options::recursive);
  const std::string quoted = "'" + odd.string() + "'";
  int code = -1;
  const std::string out = output_of("cd " + root_.string() + " && " + kBinary + " chains " + quoted + " --step 600", &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_FALSE(fs::exists(root_ / "INJECTED"));
  EXPECT_TRUE(fs::exists(odd / "chains/step_600.csv"));
}
