// Determinism promises (ARCHITECTURE.md): the same scene gives the same state digest on
// every repeat, for any thread count (P3), for any Verlet skin (list rebuild timing is
// invisible), and equal to a pinned golden value (P4). A deliberate physics change must
// update the golden values (tests/determinism_scenes.hpp), visibly, in review. The vector
// kernels and the pair ring: tests/test_vector_kernels.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cstring>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <stdexcept>
#include <string>

#include <omp.h>

#include "engine/adaptive_skin.hpp"
#include "engine/simulation.hpp"
#include "checkpoint/scenario.hpp"
#include "tests/ci_scene.hpp"
#include "tests/determinism_scenes.hpp"
#include "tools/src/scene_setup.hpp"

using namespace dragsim;

namespace {

long wall_changes_in(const std::vector<ContactChange>& changes) {
  return std::count_if(changes.begin(), changes.end(), [](const ContactChange& c) { return c.second >= kBottomWall; });
}

std::uint64_t run_scene(const std::vector<std::string>& overrides, int threads, long steps = 3000) {
  const Scenario s = ci_scenario(overrides);
  // The packing depends on the geometry only; build it once per scene and reuse it.
  static std::map<std::string, SceneSetup> packings;
  const std::string key = s.text("box.y_boundary");
  if (!packings.count(key)) packings.emplace(key, build_scene(s, ""));
  const SceneSetup& setup = packings.at(key);
  Simulation sim(s.model(), setup.bodies, setup.has_tracer, threads);
  sim.run(steps);
  return sim.state_digest();
}

// A seeded generator, the same on every machine: next(below) is in [0, below).
class Lcg {
 public:
  explicit Lcg(std::uint64_t seed) : state_(seed) {}
  long next(long below) {
    state_ = state_ * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<long>((state_ >> 33) % static_cast<std::uint64_t>(below));
  }

 private:
  std::uint64_t state_;
};

// Random cuts (in blocks) for `threads` shares of `blocks` blocks; empty shares included.
std::vector<long> random_cuts(Lcg& rng, int threads, long blocks) {
  std::vector<long> cuts = {0};
  for (int t = 1; t < threads; ++t) cuts.push_back(rng.next(blocks + 1));
  cuts.push_back(blocks);
  std::sort(cuts.begin(), cuts.end());
  return cuts;
}

std::string hex(std::uint64_t v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "0x%016llxULL", static_cast<unsigned long long>(v));
  return buf;
}

}  // namespace

TEST(Determinism, SameDigestForOneTwoThreeAndEightThreadsRepeated) {
  for (const CiScene& scene : ci_scenes()) {
    const std::uint64_t reference = run_scene(scene.overrides, 1);
    for (int repeat = 0; repeat < 2; ++repeat)
      for (int threads : {1, 2, 3, 8})
        EXPECT_EQ(run_scene(scene.overrides, threads), reference)
            << scene.name << ": threads " << threads << ", repeat " << repeat;
  }
}

TEST(Determinism, VerletSkinNeverChangesTheTrajectory) {
  // The skin only changes which non-touching pairs the list holds and when it is rebuilt;
  // sums run over touching pairs by partner id, so the bits must not move: fixed skins,
  // and the adaptive skin (the default) from a small and a large start.
  const std::vector<std::vector<std::string>> skins = {{"run.skin=0.1", "run.adaptive_skin=false"},
                                                       {"run.skin=0.7", "run.adaptive_skin=false"},
                                                       {"run.skin=0.03"},
                                                       {"run.skin=0.7"}};
  for (const CiScene& scene : ci_scenes()) {
    const std::uint64_t reference = run_scene(scene.overrides, 1);
    for (const auto& skin : skins) {
      auto o = scene.overrides;
      o.insert(o.end(), skin.begin(), skin.end());
      EXPECT_EQ(run_scene(o, 2), reference) << scene.name << " with " << skin.front() << (skin.size() > 1 ? ", fixed" : ", adaptive");
    }
  }
}

TEST(Determinism, PinnedGoldenDigestsForTheCiScenes) {
  for (const CiScene& scene : ci_scenes()) {
    const std::uint64_t digest = run_scene(scene.overrides, 1);
    EXPECT_EQ(digest, scene.golden) << scene.name << ": digest is " << hex(digest)
                                    << "; if the physics changed on purpose, pin the new value in "
                                       "tests/test_determinism.cpp";
  }
}

namespace {
// Runs the frictional CI scene to `split`, snapshots, restores into a fresh engine, and
// runs on to `total`; returns the final digest.
std::uint64_t split_run(const Scenario& s, const SceneSetup& setup, long split, long total, int threads) {
  Simulation first(s.model(), setup.bodies, setup.has_tracer, threads);
  first.run(split);
  Simulation second = Simulation::restore(s.model(), first.snapshot(), setup.has_tracer, threads);
  EXPECT_EQ(second.state_digest(), first.state_digest()) << "restore must reproduce the digest at once";
  second.run(total - split);
  return second.state_digest();
}
}  // namespace

// P1: a run split at step k (snapshot, restore into a new engine, continue) is bitwise the
// unbroken run, at a list-rebuild step, between rebuilds, at a contact-creation step and at
// a contact-break step.
TEST(Determinism, SnapshotRestoreSplitRunIsBitwiseTheUnbrokenRun) {
  for (const char* friction : {"grains.mu_s=0.2", "grains.mu_s=0"}) {
    // Frequent rebuilds (skin 0.1), so one falls inside the run.
    const Scenario s = ci_scenario({friction, "plate.mu=1e-3", "run.skin=0.1"});
    const SceneSetup setup = build_scene(s, "");
    const long total = 3000;
    Simulation reference(s.model(), setup.bodies, setup.has_tracer, 1);
    long rebuild_step = -1, quiet_step = -1, creation_step = -1, break_step = -1;
    long rebuilds = reference.contacts().rebuild_count(), touching = reference.touching_pairs();
    for (long k = 1; k <= total; ++k) {
      reference.step();
      const long r = reference.contacts().rebuild_count(), t = reference.touching_pairs();
      if (k > 200) {
        if (rebuild_step < 0 && r > rebuilds) rebuild_step = k;
        if (quiet_step < 0 && r == rebuilds && rebuild_step > 0) quiet_step = k;
        if (creation_step < 0 && t > touching) creation_step = k;
        if (break_step < 0 && t < touching) break_step = k;
      }
      rebuilds = r;
      touching = t;
    }
    ASSERT_GT(rebuild_step, 0);
    ASSERT_GT(quiet_step, 0);
    ASSERT_GT(creation_step, 0);
    ASSERT_GT(break_step, 0);
    for (long split : {rebuild_step, quiet_step, creation_step, break_step})
      for (int threads : {1, 2})
        EXPECT_EQ(split_run(s, setup, split, total, threads), reference.state_digest())
            << friction << ": split at step " << split << " with " << threads << " threads";
  }
}

// The contact changes a restored engine reports (the event stream's contact begin/end) are
// the unbroken run's, step by step, walls included.
TEST(Determinism, RestoredEngineReportsTheSameContactChanges) {
  const Scenario s = ci_scenario();
  const SceneSetup setup = build_scene(s, "");
  Simulation reference(s.model(), setup.bodies, setup.has_tracer, 1);
  reference.run(400);
  Simulation restored = Simulation::restore(s.model(), reference.snapshot(), setup.has_tracer, 2);
  // A third engine collects the changes inside its steps, thread by thread (as the event
  // stream asks): the same list as the scan of every flag.
  Simulation listed = Simulation::restore(s.model(), reference.snapshot(), setup.has_tracer, 3);
  listed.list_contact_changes(true);
  std::vector<ContactChange> a, b, c;
  long changes = 0, wall_changes = 0;
  for (int k = 0; k < 1500; ++k) {
    reference.step();
    restored.step();
    listed.step();
    reference.contact_changes(a);
    restored.contact_changes(b);
    listed.contact_changes(c);
    ASSERT_TRUE(same_changes(a, b)) << "restored, step " << reference.step_count();
    ASSERT_TRUE(same_changes(a, c)) << "listed, step " << reference.step_count();
    wall_changes += wall_changes_in(a);
    changes += a.size();
  }

  EXPECT_GT(changes, 10) << "the scene must actually make and break contacts";
  EXPECT_EQ(reference.state_digest(), restored.state_digest());
  std::printf("contact changes compared: %ld (walls %ld)\n", changes, wall_changes);
}

// Wall contacts too: grains thrown at both walls (four blocks of 64 bodies, so that every
// thread has a share), their changes collected in the step by 2 or 3 threads, with the
// thread count and the listing switched between steps, against the scan of every flag.
TEST(Determinism, ListedWallContactChangesMatchTheScan) {
  Model m;
  m.box_x = 140;
  m.box_y = 20;
  m.rolling_resistance = 0.0;
  Bodies b;
  for (int k = 0; k < 200; ++k) {  // two rows of 100, 0.3 d from the walls
    b.add(0.6 + 1.3 * (k / 2), k % 2 ? 0.8 : 19.2, 1.0, 1.0);
    b.vy[k] = k % 2 ? -0.2 : 0.2;  // towards the nearer wall
    b.vx[k] = 0.01 * (k % 5);
  }
  Simulation scan(m, b, false, 1), listed(m, b, false, 3);
  listed.list_contact_changes(true);
  std::vector<ContactChange> a, c;
  long wall_changes = 0;
  for (int k = 0; k < 4000; ++k) {
    if (k % 500 == 250) listed.set_threads(k % 1000 == 250 ? 2 : 3);
    if (k == 1700) listed.list_contact_changes(false);
    if (k == 1800) listed.list_contact_changes(true);
    scan.step();
    listed.step();
    scan.contact_changes(a);
    listed.contact_changes(c);
    ASSERT_TRUE(same_changes(a, c)) << "step " << k;
    wall_changes += wall_changes_in(a);
  }
  EXPECT_GT(wall_changes, 300) << "grains must hit and leave both walls";
  EXPECT_EQ(scan.state_digest(), listed.state_digest());
}

// A step that leaves its second half-kick pending (StepEnd::kick_pending) has the next step
// do it in the same pass as its first: the same operations, so the same bits as complete
// steps. Compared in every CI scene (walls, plate friction, periodic y), on one and two
// threads, with an irregular pattern of complete and pending steps: the digest at every
// complete step and the contact changes at every step, pending ones included.
TEST(Determinism, PendingSecondHalfKickIsBitwiseTheCompleteStep) {
  for (const CiScene& scene : ci_scenes()) {
    const Scenario s = ci_scenario(scene.overrides);
    const SceneSetup setup = build_scene(s, "");
    for (int threads : {1, 2}) {
      Simulation complete(s.model(), setup.bodies, setup.has_tracer, 1);
      Simulation pending(s.model(), setup.bodies, setup.has_tracer, threads);
      pending.list_contact_changes(true);
      std::vector<ContactChange> a, b;
      long compared = 0, changes = 0;
      for (int k = 1; k <= 1200; ++k) {
        // Runs of 0 to 9 pending steps between complete ones.
        const bool finish = k % 13 == 0 || k % 7 == 3 || k % 29 == 1 || k == 1200;
        complete.step();
        pending.step(finish ? StepEnd::complete : StepEnd::kick_pending);
        ASSERT_EQ(pending.kick_pending(), !finish);
        complete.contact_changes(a);
        pending.contact_changes(b);
        ASSERT_TRUE(same_changes(a, b)) << scene.name << ": step " << k;
        changes += a.size();
        if (finish) {
          ASSERT_EQ(complete.state_digest(), pending.state_digest()) << scene.name << ": step " << k << ", threads " << threads;
          const ForceBalance fa = complete.force_balance(), fb = pending.force_balance();
          ASSERT_EQ(fa.plate_x, fb.plate_x);
          ASSERT_EQ(fa.wall_x, fb.wall_x);
          double ax, ay, bx, by;
          complete.grain_mean_velocity(ax, ay);
          pending.grain_mean_velocity(bx, by);
          ASSERT_EQ(ax, bx);
          ASSERT_EQ(ay, by);
          ++compared;
        }
      }
      EXPECT_GT(compared, 80);
      EXPECT_GT(changes, 10) << scene.name << ": the scene must make and break contacts";
      // complete_kick() finishes a pending step exactly as a complete step would have.
      complete.step();
      pending.step(StepEnd::kick_pending);
      pending.complete_kick();
      pending.complete_kick();  // nothing pending: no change
      EXPECT_EQ(complete.state_digest(), pending.state_digest()) << scene.name;
    }
  }
}

// While a second half-kick is pending the velocities are half a step behind: everything
// that reads them refuses with a message naming the fix, and what needs only positions
// and forces still answers.
TEST(Determinism, PendingKickRefusesVelocityReads) {
  const Scenario s = ci_scenario();
  const SceneSetup setup = build_scene(s, "");
  Simulation sim(s.model(), setup.bodies, setup.has_tracer, 2);
  sim.step(StepEnd::kick_pending);
  auto refuses = [](auto&& read) {
    try {
      read();
    } catch (const std::logic_error& e) {
      return std::string(e.what()).find("complete_kick") != std::string::npos;
    }
    return false;
  };
  double vx, vy;
  EXPECT_TRUE(refuses([&] { (void)sim.bodies(); }));
  EXPECT_TRUE(refuses([&] { (void)sim.snapshot(); }));
  EXPECT_TRUE(refuses([&] { (void)sim.state_digest(); }));
  EXPECT_TRUE(refuses([&] { (void)sim.kinetic_energy(); }));
  EXPECT_TRUE(refuses([&] { (void)sim.force_balance(); }));
  EXPECT_TRUE(refuses([&] { sim.grain_mean_velocity(vx, vy); }));
  std::vector<ContactChange> changes;
  std::vector<ChainContact> chain;
  EXPECT_NO_THROW(sim.contact_changes(changes));
  EXPECT_NO_THROW(sim.force_chain(chain));
  EXPECT_NO_THROW((void)sim.largest_overlap());
  EXPECT_NO_THROW((void)sim.elastic_energy());
  sim.complete_kick();
  EXPECT_NO_THROW((void)sim.bodies());
  EXPECT_NO_THROW((void)sim.state_digest());
}

// Load balancing moves the threads' cuts while a run goes on (engine/thread_shares.hpp).
// The bits must not depend on where they lie: here they jump to new places, empty shares
// and a partial last block included, before every step, against one thread's run; the
// pair forces' cuts every other step the same as the bodies', else apart from them.
TEST(Determinism, MovingThreadSharesNeverChangeTheBits) {
  Lcg rng(12345);
  for (const CiScene& scene : ci_scenes()) {
    const Scenario s = ci_scenario(scene.overrides);
    const SceneSetup setup = build_scene(s, "");
    const long blocks = sum_blocks(static_cast<long>(setup.bodies.size()));
    Simulation one(s.model(), setup.bodies, setup.has_tracer, 1);
    Simulation moving(s.model(), setup.bodies, setup.has_tracer, 3);
    one.list_contact_changes(true);
    moving.list_contact_changes(true);
    std::vector<ContactChange> a, b;
    for (int k = 1; k <= 600; ++k) {
      // The pair forces' cuts apart from the bodies' (each phase is balanced on its own).
      const std::vector<long> cuts = random_cuts(rng, 3, blocks);
      moving.fix_thread_shares(cuts, k % 2 == 0 ? cuts : random_cuts(rng, 3, blocks));
      const StepEnd end = k % 10 == 0 ? StepEnd::complete : StepEnd::kick_pending;
      one.step(end);
      moving.step(end);
      one.contact_changes(a);
      moving.contact_changes(b);
      ASSERT_TRUE(same_changes(a, b)) << scene.name << ": step " << k;
      if (end == StepEnd::complete) {
        ASSERT_EQ(one.state_digest(), moving.state_digest()) << scene.name << ": step " << k;
        ASSERT_EQ(one.force_balance().wall_x, moving.force_balance().wall_x) << scene.name;
        ASSERT_EQ(one.force_balance().plate_x, moving.force_balance().plate_x) << scene.name;
      }
    }
  }
}

// A step's force pass goes chunk by chunk of bodies: pair forces (a thread alone), gather,
// the next kicks and drift (Simulation::force_pass). Its chunks must never change the bits:
// here chunks of one and three blocks (so many chunks per share, and pairs that span chunk
// ends) on one, two and three threads, in advances of 1 to 20 steps with the cuts (the
// bodies' and, apart, the pair forces') jumping before each, against one thread with the
// default chunk (one chunk for these scenes), comparing every step's contact changes and
// every complete step's digest and force sums.
TEST(Determinism, ForcePassChunksNeverChangeTheBits) {
  Lcg rng(777);
  for (const CiScene& scene : ci_scenes()) {
    const Scenario s = ci_scenario(scene.overrides);
    const SceneSetup setup = build_scene(s, "");
    const long blocks = sum_blocks(static_cast<long>(setup.bodies.size()));
    ASSERT_GE(blocks, 6) << scene.name << ": too few bodies for several chunks per share";
    for (const long chunk : {1L, 3L}) {
      for (const int threads : {1, 2, 3}) {
        Simulation reference(s.model(), setup.bodies, setup.has_tracer, 1);
        Simulation chunked(s.model(), setup.bodies, setup.has_tracer, threads);
        chunked.set_pass_chunk(chunk);
        reference.list_contact_changes(true);
        chunked.list_contact_changes(true);
        std::vector<ContactChange> a, b;
        long changes = 0, completes = 0;
        // Stretches of 1 to 20 steps in one advance() (the kick-drift inside the pass is
        // what they run), each ending complete or with its kick pending; the cuts jump
        // before each.
        while (reference.step_count() < 1500) {
          if (threads > 1) chunked.fix_thread_shares(random_cuts(rng, threads, blocks), random_cuts(rng, threads, blocks));
          const long steps = 1 + rng.next(20);
          const StepEnd end = rng.next(3) == 0 ? StepEnd::complete : StepEnd::kick_pending;
          const long from = reference.step_count() + 1;
          reference.advance(steps, end);
          chunked.advance(steps, end);
          for (long step = from; step <= reference.step_count(); ++step) {
            reference.contact_changes(step, a);
            chunked.contact_changes(step, b);
            changes += static_cast<long>(a.size());
            ASSERT_TRUE(same_changes(a, b))
                << scene.name << ": chunk " << chunk << ", threads " << threads << ", step " << step;
          }
          if (end == StepEnd::complete) {
            ++completes;
            ASSERT_EQ(reference.state_digest(), chunked.state_digest())
                << scene.name << ": chunk " << chunk << ", threads " << threads << ", step " << reference.step_count();
            ASSERT_EQ(reference.force_balance().wall_x, chunked.force_balance().wall_x) << scene.name;
            ASSERT_EQ(reference.force_balance().plate_x, chunked.force_balance().plate_x) << scene.name;
          }
        }
        EXPECT_GT(changes, 0) << scene.name << ": no contact changed, so the lists were not compared";
        EXPECT_GT(completes, 10) << scene.name;
        EXPECT_GT(chunked.contacts().rebuild_count(), 1) << scene.name << ": no list rebuild inside an advance";
      }
    }
  }
  const SceneSetup setup = build_scene(ci_scenario(), "");
  Simulation sim(ci_scenario().model(), setup.bodies, setup.has_tracer, 1);
  EXPECT_THROW(sim.set_pass_chunk(0), std::invalid_argument);
}

// A team thread that reaches a step's vote before the others computes its next pass's first
// pairs while it waits (Simulation::Headstart), and puts them back when the vote asks for a
// rebuild. Neither may change a bit: with list rebuilds every 80 steps or so, contact
// changes listed, stretches that end complete or with the kick pending, and random cuts.
TEST(Determinism, HeadStartWhileWaitingAtTheVoteNeverChangesTheBits) {
  if (omp_get_num_procs() < 2) GTEST_SKIP() << "a team spins at its own barrier only with a CPU per thread";
  Lcg rng(4242);
  long undone = 0;
  for (const CiScene& scene : ci_scenes()) {
    const Scenario s = rebuilding_scenario(scene);
    const SceneSetup setup = build_scene(s, "");
    Simulation reference(s.model(), setup.bodies, setup.has_tracer, 1);
    Simulation team(s.model(), setup.bodies, setup.has_tracer, 2);
    Simulation small_chunks(s.model(), setup.bodies, setup.has_tracer, 2);
    Simulation cut(s.model(), setup.bodies, setup.has_tracer, 2);  // random body and pair cuts
    Simulation without(s.model(), setup.bodies, setup.has_tracer, 2);
    small_chunks.set_pass_chunk(1);  // a head start of one block's pairs, often used up
    without.set_headstart(false);
    const long blocks = sum_blocks(static_cast<long>(setup.bodies.size()));
    for (Simulation* sim : {&reference, &team, &small_chunks, &cut, &without}) sim->list_contact_changes(true);
    std::vector<ContactChange> a, b;
    while (reference.step_count() < 2000) {
      const long steps = 1 + rng.next(40);
      const StepEnd end = rng.next(3) == 0 ? StepEnd::complete : StepEnd::kick_pending;
      const long from = reference.step_count() + 1;
      // Empty shares included, and pair shares apart from the body shares.
      cut.fix_thread_shares(random_cuts(rng, 2, blocks), random_cuts(rng, 2, blocks));
      for (Simulation* sim : {&reference, &team, &small_chunks, &cut, &without}) sim->advance(steps, end);
      for (long step = from; step <= reference.step_count(); ++step) {
        reference.contact_changes(step, a);
        for (Simulation* sim : {&team, &small_chunks, &cut}) {
          sim->contact_changes(step, b);
          ASSERT_TRUE(same_changes(a, b)) << scene.name << ", step " << step << (sim == &cut ? ", random cuts" : "")
                                          << (sim == &small_chunks ? ", one-block chunks" : "");
        }
      }
      if (end == StepEnd::complete) {
        const std::uint64_t digest = reference.state_digest();
        ASSERT_EQ(digest, team.state_digest()) << scene.name << ", step " << reference.step_count();
        ASSERT_EQ(digest, small_chunks.state_digest()) << scene.name << ", one-block chunks, step " << reference.step_count();
        ASSERT_EQ(digest, cut.state_digest()) << scene.name << ", random cuts, step " << reference.step_count();
        ASSERT_EQ(digest, without.state_digest()) << scene.name << ", no head start, step " << reference.step_count();
      }
    }
    team.complete_kick();
    reference.complete_kick();
    EXPECT_EQ(reference.state_digest(), team.state_digest()) << scene.name;
    EXPECT_GT(team.contacts().rebuild_count(), 10) << scene.name << ": too few list rebuilds to undo a head start";
    EXPECT_GT(team.headstart_counts().pairs, 0) << scene.name << ": no thread computed a pair while it waited";
    EXPECT_GT(small_chunks.headstart_counts().pairs, 0) << scene.name;
    EXPECT_GT(cut.headstart_counts().pairs, 0) << scene.name;
    EXPECT_EQ(without.headstart_counts().pairs, 0) << scene.name;
    std::printf("%s: %ld rebuilds; head starts %ld pairs, %ld undone; one-block chunks %ld pairs, %ld undone\n",
                scene.name, team.contacts().rebuild_count(), team.headstart_counts().pairs,
                team.headstart_counts().undone, small_chunks.headstart_counts().pairs, small_chunks.headstart_counts().undone);
    undone += team.headstart_counts().undone + small_chunks.headstart_counts().undone;
  }
  // Whether a waiting thread had begun when a rebuild was voted depends on timing; over some
  // hundred rebuilds in all it does (typically in most of them).
  EXPECT_GT(undone, 0) << "no head start was put back before a rebuild";
}

namespace {
std::uint64_t bits(double v) {
  std::uint64_t u;
  std::memcpy(&u, &v, sizeof u);
  return u;
}

// Two samples field by field, bit for bit (NaN equals the same NaN).
::testing::AssertionResult same_sample(const StepSample& a, const StepSample& b) {
  const double fa[] = {a.time, a.x, a.y, a.vx, a.vy, a.omega, a.forces.tracer_contact_x, a.forces.tracer_contact_y,
                       a.forces.wall_x, a.forces.plate_x, a.grains_vx, a.grains_vy};
  const double fb[] = {b.time, b.x, b.y, b.vx, b.vy, b.omega, b.forces.tracer_contact_x, b.forces.tracer_contact_y,
                       b.forces.wall_x, b.forces.plate_x, b.grains_vx, b.grains_vy};
  if (a.step != b.step) return ::testing::AssertionFailure() << "step " << a.step << " against " << b.step;
  for (std::size_t k = 0; k < std::size(fa); ++k)
    if (bits(fa[k]) != bits(fb[k]))
      return ::testing::AssertionFailure() << "step " << a.step << ", field " << k << ": " << fa[k] << " against " << fb[k];
  return ::testing::AssertionSuccess();
}
}  // namespace

// A run's samples (the lines of tracer.csv) are taken inside the step's pass when the step
// does not end an advance (Simulation::advance with sample_every). They must be the very
// values that sample() reads after an advance ending complete at that step: here against
// such a run, every 10 steps, on one to three threads with the cuts (both phases') jumping,
// in chunks of one block and of five (a sampled step's vector pass sums four whole blocks
// side by side, engine/half_kick.cpp), with advances of 1 to 60 steps that end anywhere,
// and with the scalar kernel, whose sampled step takes the two loops.
TEST(Determinism, SamplesInsideAnAdvanceAreTheSamplesAtItsEnd) {
  Lcg rng(4242);
  constexpr long every = 10, steps = 600;
  for (const CiScene& scene : ci_scenes()) {
    const Scenario s = ci_scenario(scene.overrides);
    const SceneSetup setup = build_scene(s, "");
    const long blocks = sum_blocks(static_cast<long>(setup.bodies.size()));
    std::vector<StepSample> expected;
    Simulation stops(s.model(), setup.bodies, setup.has_tracer, 1);
    while (stops.step_count() < steps) {
      stops.advance(every, StepEnd::complete);
      expected.push_back(stops.sample());
    }
    struct Way { int threads; long chunk_blocks; PairKernel kernel; };
    for (const Way way : {Way{1, 1, PairKernel::automatic}, Way{2, 1, PairKernel::automatic}, Way{3, 1, PairKernel::automatic},
                          Way{1, 5, PairKernel::automatic}, Way{2, 5, PairKernel::automatic}, Way{2, 5, PairKernel::scalar}}) {
      const int threads = way.threads;
      SCOPED_TRACE("chunks of " + std::to_string(way.chunk_blocks) + " blocks" +
                   (way.kernel == PairKernel::scalar ? ", scalar kernel" : ""));
      Simulation sim(s.model(), setup.bodies, setup.has_tracer, threads);
      sim.set_pass_chunk(way.chunk_blocks);
      sim.set_pair_kernel(way.kernel);
      std::vector<StepSample> got;
      while (sim.step_count() < steps) {
        if (threads > 1) sim.fix_thread_shares(random_cuts(rng, threads, blocks), random_cuts(rng, threads, blocks));
        const long n = std::min(steps - sim.step_count(), 1 + rng.next(60));
        const bool at_sample = (sim.step_count() + n) % every == 0;
        sim.advance(n, at_sample || rng.next(2) == 0 ? StepEnd::complete : StepEnd::kick_pending, every);
        got.insert(got.end(), sim.samples().begin(), sim.samples().end());
      }
      ASSERT_EQ(got.size(), expected.size()) << scene.name << ", threads " << threads;
      for (std::size_t k = 0; k < got.size(); ++k)
        ASSERT_TRUE(same_sample(got[k], expected[k])) << scene.name << ", threads " << threads;
      EXPECT_EQ(sim.state_digest(), stops.state_digest()) << scene.name << ", threads " << threads;
    }
  }
  const SceneSetup setup = build_scene(ci_scenario(), "");
  Simulation sim(ci_scenario().model(), setup.bodies, setup.has_tracer, 1);
  // A sample step at the end of an advance is read from the state: it must be complete.
  EXPECT_THROW(sim.advance(10, StepEnd::kick_pending, 5), std::logic_error);
  EXPECT_THROW(sim.advance(3, StepEnd::complete, -1), std::invalid_argument);
  EXPECT_EQ(sim.step_count(), 0);
}

// The list is rebuilt exactly at the steps where a grain has moved more than half the
// skin since the last build, or the tracer more than its reach (engine: kick_drift). The
// engine looks at the displacements only when a bound on them (dt |v|max summed) could
// have got there; this checks, step by step and with the engine's own expressions, that
// it never skips a needed rebuild nor adds one, with the shares moving (which makes each
// thread look afresh) and with balancing on.
TEST(Determinism, ListRebuildsExactlyWhenADisplacementPassesHalfTheSkin) {
  for (const char* boundary : {"box.y_boundary=walls", "box.y_boundary=periodic"}) {
    for (const char* adaptive : {"run.adaptive_skin=false", "run.adaptive_skin=true"}) {
      const Scenario s = ci_scenario({boundary, adaptive, "run.skin=0.05", "tracer.force=20"});
      const SceneSetup setup = build_scene(s, "");
      const Model& m = s.model();
      for (bool move_shares : {false, true}) {
        Simulation sim(m, setup.bodies, setup.has_tracer, 2);
        const long blocks = sum_blocks(static_cast<long>(setup.bodies.size()));
        long rebuilds = 0, built_at = 0;
        for (int k = 1; k <= 1500; ++k) {
          if (move_shares && k % 37 == 0) sim.fix_thread_shares({0, (k * 7) % (blocks + 1), blocks});
          if (move_shares && k % 37 == 20) sim.set_load_balancing(true);
          const ContactList& c = sim.contacts();
          // The skin of the list in use (an adaptive one moves at each rebuild).
          const double half_skin = 0.5 * c.skin(), reach = c.tracer_skin() - half_skin;
          if (!m.adaptive_skin) {
            EXPECT_EQ(c.skin(), m.skin);
          }
          EXPECT_GE(c.skin(), m.skin);
          EXPECT_LE(c.skin(), kLargestSkinFactor * m.skin);
          const PageArray<double> x0 = c.reference_x(), y0 = c.reference_y();
          const PageArray<std::int32_t> ix0 = c.reference_image_x(), iy0 = c.reference_image_y();
          const long before = c.rebuild_count();
          sim.step();
          const Bodies& b = sim.bodies();
          double worst = 0.0;
          for (std::size_t i = 1; i < b.size(); ++i) {
            const double dx = (b.x[i] - x0[i]) + m.box_x * (b.image_x[i] - ix0[i]);
            const double dy = (b.y[i] - y0[i]) + m.box_y * (b.image_y[i] - iy0[i]);
            worst = std::max(worst, dx * dx + dy * dy);
          }
          const double tx = (b.x[0] - x0[0]) + m.box_x * (b.image_x[0] - ix0[0]);
          const double ty = (b.y[0] - y0[0]) + m.box_y * (b.image_y[0] - iy0[0]);
          const bool due = worst > half_skin * half_skin || tx * tx + ty * ty > reach * reach;
          const bool rebuilt = sim.contacts().rebuild_count() > before;
          ASSERT_EQ(rebuilt, due) << boundary << ", step " << k << ": largest grain displacement "
                                  << std::sqrt(worst) << " against half the skin " << half_skin;
          rebuilds += rebuilt;
          if (rebuilt) {
            // The new list's skin: the rule at the largest grain drift per step since the
            // last build (k - built_at steps), or run.skin when fixed.
            const double expected = m.adaptive_skin ? adaptive_skin(m.skin, std::sqrt(worst) / static_cast<double>(k - built_at)) : m.skin;
            EXPECT_EQ(sim.contacts().skin(), expected) << boundary << ", step " << k;
            built_at = k;
          }
        }
        EXPECT_GT(rebuilds, 5) << boundary << ": the run must rebuild its list several times; skin " << m.skin << ", count " << sim.contacts().rebuild_count();
        // This scene drifts fast (F_ex = 20): the adaptive skin must have widened.
        if (m.adaptive_skin) {
          EXPECT_GT(sim.contacts().skin(), m.skin) << boundary;
        }
      }
    }
  }
}

// advance(k) runs k steps in one parallel region: the same bits as k calls of step(),
// and the same contact changes, step by step, read back from its lists afterwards.
TEST(Determinism, AdvanceInOneRegionIsBitwiseSingleSteps) {
  for (const CiScene& scene : ci_scenes()) {
    const Scenario s = rebuilding_scenario(scene);  // list rebuilds inside the segments
    const SceneSetup setup = build_scene(s, "");
    for (int threads : {1, 2, 3}) {
      Simulation single(s.model(), setup.bodies, setup.has_tracer, 1);
      Simulation segments(s.model(), setup.bodies, setup.has_tracer, threads);
      single.list_contact_changes(true);
      segments.list_contact_changes(true);
      std::vector<ContactChange> a, b;
      long changes = 0;
      for (long length : {1L, 7L, 10L, 1L, 33L, 50L, 120L, 3L, 25L, 400L, 350L}) {
        std::vector<std::vector<ContactChange>> expected;
        for (long k = 0; k < length; ++k) {
          single.step(k + 1 < length ? StepEnd::kick_pending : StepEnd::complete);
          single.contact_changes(a);
          expected.push_back(a);
        }
        segments.advance(length, StepEnd::complete);
        ASSERT_EQ(segments.step_count(), single.step_count());
        ASSERT_EQ(segments.state_digest(), single.state_digest()) << scene.name << ", threads " << threads;
        // The same lists too: the adaptive skin's choices do not depend on the segments.
        ASSERT_EQ(segments.contacts().rebuild_count(), single.contacts().rebuild_count()) << scene.name;
        ASSERT_EQ(segments.contacts().skin(), single.contacts().skin()) << scene.name;
        const long first = segments.step_count() - length + 1;
        for (long k = 0; k < length; ++k) {
          segments.contact_changes(first + k, b);
          ASSERT_TRUE(same_changes(expected[static_cast<std::size_t>(k)], b)) << scene.name << ": step " << first + k;
          changes += static_cast<long>(b.size());
        }
        segments.contact_changes(b);  // the last step's, as after step()
        ASSERT_TRUE(same_changes(expected.back(), b)) << scene.name;
        EXPECT_THROW(segments.contact_changes(first - 1, b), std::out_of_range);
        EXPECT_THROW(segments.contact_changes(first + length, b), std::out_of_range);
      }
      EXPECT_GT(changes, 10) << scene.name << ": the scene must make and break contacts";
      EXPECT_GT(segments.contacts().rebuild_count(), 3) << scene.name << ": rebuilds must fall inside segments";
      // A segment may end with its kick pending, like a step.
      single.step(StepEnd::kick_pending);
      single.step();
      segments.advance(2, StepEnd::kick_pending);
      EXPECT_TRUE(segments.kick_pending());
      segments.complete_kick();
      EXPECT_EQ(segments.state_digest(), single.state_digest()) << scene.name;
    }
  }
}

// OpenMP may give a team fewer threads than asked (a thread limit, nested regions). The
// engine then splits the bodies equally over the team it got, drops its drift bounds, and
// its threads wait only for the team's flags. ctest runs this under OMP_THREAD_LIMIT=2
// (SmallerOpenMPTeamIsBitwiseOneThread) with three threads asked: the same digests,
// samples and contact changes as one thread, with rebuilds and samples inside advances.
TEST(Determinism, ThreeThreadsOnAnOpenMPTeamOfTwoAreOneThreadsBits) {
  int team = 0;
#pragma omp parallel num_threads(3)
  {
#pragma omp single
    team = omp_get_num_threads();
  }
  const bool expected = std::getenv("DRAGSIM_EXPECT_TEAM_OF_TWO") != nullptr;
  if (team != 2) {
    if (expected) {
      FAIL() << "OMP_THREAD_LIMIT=2 should give a team of 2 for 3 threads, got " << team;
    }
    GTEST_SKIP() << "needs OMP_THREAD_LIMIT=2 (ctest's SmallerOpenMPTeamIsBitwiseOneThread)";
  }
  Lcg rng(77);
  for (const CiScene& scene : ci_scenes()) {
    const Scenario s = rebuilding_scenario(scene);  // list rebuilds inside the advances
    const SceneSetup setup = build_scene(s, "");
    Simulation one(s.model(), setup.bodies, setup.has_tracer, 1);
    Simulation three(s.model(), setup.bodies, setup.has_tracer, 3);
    one.list_contact_changes(true);
    three.list_contact_changes(true);
    std::vector<ContactChange> a, b;
    long samples = 0;
    while (three.step_count() < 1500) {
      const long n = 1 + rng.next(120);
      const StepEnd end = (three.step_count() + n) % 10 == 0 || rng.next(2) == 0 ? StepEnd::complete : StepEnd::kick_pending;
      one.advance(n, end, 10);
      three.advance(n, end, 10);
      ASSERT_EQ(three.samples().size(), one.samples().size()) << scene.name;
      for (std::size_t k = 0; k < one.samples().size(); ++k)
        ASSERT_TRUE(same_sample(three.samples()[k], one.samples()[k])) << scene.name;
      samples += static_cast<long>(one.samples().size());
      for (long step = three.step_count() - n + 1; step <= three.step_count(); ++step) {
        one.contact_changes(step, a);
        three.contact_changes(step, b);
        ASSERT_TRUE(same_changes(a, b)) << scene.name << ": step " << step;
      }
      if (end == StepEnd::complete) {
        ASSERT_EQ(three.state_digest(), one.state_digest()) << scene.name;
      }
    }
    EXPECT_GT(three.contacts().rebuild_count(), 3) << scene.name << ": rebuilds must fall inside advances";
    EXPECT_GT(samples, 100) << scene.name;
  }
}

// An engine assigned from another (a = c) takes c's pass numbers: its threads' flags must
// not keep its own older numbers, or a thread could take a stale flag for its partner's
// early pairs of this pass and drift bodies those pairs still read. A review found it; with
// the flags kept, 2 of 3 runs of ten repeats failed, so thirty are run. Pair cuts apart
// from the body cuts give both threads early pairs.
TEST(Determinism, AnEngineAssignedFromAnotherStepsAsItsSourceWould) {
  const Scenario s = ci_scenario();
  const SceneSetup setup = build_scene(s, "");
  const long blocks = sum_blocks(static_cast<long>(setup.bodies.size()));
  Simulation reference(s.model(), setup.bodies, setup.has_tracer, 1);
  reference.advance(10, StepEnd::complete);
  reference.advance(20, StepEnd::complete);
  for (int repeat = 0; repeat < 30; ++repeat) {
    Simulation a(s.model(), setup.bodies, setup.has_tracer, 2), c(s.model(), setup.bodies, setup.has_tracer, 2);
    for (Simulation* sim : {&a, &c}) sim->fix_thread_shares({0, blocks / 2, blocks}, {0, 1, blocks});
    a.advance(11, StepEnd::complete);
    c.advance(10, StepEnd::complete);
    a = c;
    a.advance(20, StepEnd::complete);
    ASSERT_EQ(a.state_digest(), reference.state_digest()) << "repeat " << repeat;
  }
}

// A scene without tangential forces whose omegas and torques start at +0 keeps them +0 for
// good, so its step skips them (Simulation::spins_are_zero_for_good). The skipping engine
// must step bitwise as one that reads and writes them all: with walls and periodic, plate
// friction, no rolling resistance, list rebuilds, samples inside advances, kick-pending
// ends, 1 to 3 threads, and the scalar pair kernel (which keeps the scalar kick).
TEST(Determinism, SpinFreeStepsSkipOmegaAndTorqueWithTheSameBits) {
  Lcg rng(99);
  const std::vector<std::vector<std::string>> scenes = {
      {"grains.mu_s=0", "walls.mu_s=0"},
      {"grains.mu_s=0", "walls.mu_s=0", "plate.mu=1e-3"},
      {"grains.mu_s=0", "box.y_boundary=periodic"},
      {"grains.mu_s=0", "box.y_boundary=periodic", "contact.rolling_resistance=0"},
  };
  for (const auto& overrides : scenes) {
    const std::string name = overrides.back();
    const Scenario s = rebuilding_scenario({name.c_str(), overrides, 0});
    const SceneSetup setup = build_scene(s, "");
    for (const int threads : {1, 2, 3}) {
      for (const PairKernel kernel : {PairKernel::automatic, PairKernel::scalar}) {
        Simulation skipping(s.model(), setup.bodies, setup.has_tracer, threads);
        Simulation full(s.model(), setup.bodies, setup.has_tracer, threads);
        full.set_spin_skipping(false);
        ASSERT_TRUE(skipping.skips_spins()) << name;
        ASSERT_FALSE(full.skips_spins()) << name;
        for (Simulation* sim : {&skipping, &full}) sim->set_pair_kernel(kernel);
        long completes = 0;
        while (full.step_count() < 900) {
          const long steps = 1 + rng.next(40);
          const bool complete = rng.next(3) == 0;
          const long end_step = full.step_count() + steps;
          // A sample step that ends an advance must end it complete.
          const StepEnd end = complete || end_step % 10 == 0 ? StepEnd::complete : StepEnd::kick_pending;
          skipping.advance(steps, end, 10);
          full.advance(steps, end, 10);
          ASSERT_EQ(skipping.samples().size(), full.samples().size());
          for (std::size_t k = 0; k < full.samples().size(); ++k) {
            ASSERT_EQ(skipping.samples()[k].vx, full.samples()[k].vx) << name << ", step " << full.samples()[k].step;
            ASSERT_EQ(skipping.samples()[k].forces.tracer_contact_x, full.samples()[k].forces.tracer_contact_x) << name;
          }
          if (end == StepEnd::complete) {
            ++completes;
            ASSERT_EQ(skipping.state_digest(), full.state_digest())
                << name << ", threads " << threads << ", step " << full.step_count();
          }
        }
        skipping.complete_kick();
        full.complete_kick();
        EXPECT_EQ(skipping.state_digest(), full.state_digest()) << name << ", threads " << threads;
        EXPECT_GT(completes, 5) << name;
        EXPECT_GT(skipping.contacts().rebuild_count(), 2) << name << ": rebuilds inside advances";
        for (std::size_t i = 0; i < skipping.bodies().size(); ++i) {
          ASSERT_EQ(std::bit_cast<std::uint64_t>(skipping.bodies().omega[i]), 0u) << name << ": body " << i;
          ASSERT_EQ(std::bit_cast<std::uint64_t>(skipping.bodies().torque[i]), 0u) << name << ": body " << i;
        }
      }
    }
  }
}

// Where a spin can be or become nonzero, no step skips them: tangential forces between
// grains or at the walls, an omega given at the start (it decays under rolling
// resistance), a -0 (the kick turns it into +0), a torque left by a frictional run.
TEST(Determinism, SpinsAreSkippedOnlyWhereTheyStayZero) {
  auto skips = [](const std::vector<std::string>& overrides, auto&& edit) {
    const Scenario s = ci_scenario(overrides);
    SceneSetup setup = build_scene(s, "");
    edit(setup.bodies);
    Simulation sim(s.model(), setup.bodies, setup.has_tracer, 1);
    sim.set_spin_skipping(true);  // asks; granted only where it applies
    // Whatever it chose, its steps are those of the full kick.
    Simulation full(s.model(), setup.bodies, setup.has_tracer, 1);
    full.set_spin_skipping(false);
    sim.run(150);
    full.run(150);
    EXPECT_EQ(sim.state_digest(), full.state_digest()) << overrides.size() << " overrides";
    return sim.skips_spins();
  };
  auto as_built = [](Bodies&) {};
  EXPECT_TRUE(skips({"grains.mu_s=0", "walls.mu_s=0"}, as_built));
  EXPECT_TRUE(skips({"grains.mu_s=0", "box.y_boundary=periodic"}, as_built));
  EXPECT_FALSE(skips({}, as_built)) << "frictional grains";
  EXPECT_FALSE(skips({"grains.mu_s=0"}, as_built)) << "friction at the walls";
  EXPECT_FALSE(skips({"grains.mu_s=0", "walls.mu_s=0"}, [](Bodies& b) { b.omega[7] = 0.25; })) << "an omega given";
  EXPECT_FALSE(skips({"grains.mu_s=0", "walls.mu_s=0"}, [](Bodies& b) { b.omega[7] = -0.0; })) << "a -0 omega";

  // The given omega decays as the full kick has it (exp(-zeta h / I) per half-kick).
  {
    const Scenario s = ci_scenario({"grains.mu_s=0", "walls.mu_s=0"});
    SceneSetup setup = build_scene(s, "");
    setup.bodies.omega[7] = 0.25;
    Simulation sim(s.model(), setup.bodies, setup.has_tracer, 1);
    sim.run(10);
    EXPECT_GT(sim.bodies().omega[7], 0.0);
    EXPECT_LT(sim.bodies().omega[7], 0.25);
  }
  // A restored state whose omegas are +0 but one torque is not (the first half-kick reads
  // it): refused, and stepped as the full kick steps it.
  {
    const Scenario s = ci_scenario({"grains.mu_s=0", "walls.mu_s=0"});
    const SceneSetup setup = build_scene(s, "");
    Simulation run(s.model(), setup.bodies, setup.has_tracer, 1);
    run.run(100);
    EngineState state = run.snapshot();
    state.bodies.torque[7] = 1e-3;
    Simulation asked = Simulation::restore(s.model(), state, setup.has_tracer, 1);
    Simulation full = Simulation::restore(s.model(), state, setup.has_tracer, 1);
    asked.set_spin_skipping(true);
    full.set_spin_skipping(false);
    EXPECT_FALSE(asked.skips_spins()) << "a torque given";
    asked.run(50);
    full.run(50);
    EXPECT_EQ(asked.state_digest(), full.state_digest());
    EXPECT_TRUE(Simulation::restore(s.model(), run.snapshot(), setup.has_tracer, 1).skips_spins())
        << "a spin-free run's own state, restored";
  }
  // A frictional run's state under a frictionless model: its torques and omegas are not 0.
  const Scenario frictional = ci_scenario({"walls.mu_s=0"});
  const SceneSetup setup = build_scene(frictional, "");
  Simulation run(frictional.model(), setup.bodies, setup.has_tracer, 1);
  run.run(200);
  const Scenario frictionless = ci_scenario({"grains.mu_s=0", "walls.mu_s=0"});
  Simulation branch = Simulation::restore(frictionless.model(), run.snapshot(), setup.has_tracer, 1);
  EXPECT_FALSE(branch.skips_spins());
  Simulation reference = Simulation::restore(frictionless.model(), run.snapshot(), setup.has_tracer, 1);
  reference.set_spin_skipping(false);
  branch.run(300);
  reference.run(300);
  EXPECT_EQ(branch.state_digest(), reference.state_digest());
}

// A saved state may carry a spring on a contact that is apart in the engine it is restored
// into (a branch that moves a wall or changes a radius). Restore drops it, as the contact
// is gone; a plain resume has none. Kept, it would be read when the contact touched again
// (the step zeroes a wall spring only when its body leaves the wall), and the vector pair
// loops, which rewrite a pair apart with +0 when it shares a vector with a touching pair,
// would differ from the scalar loop.
TEST(Determinism, RestoreDropsTheSpringsOfContactsApart) {
  const Scenario s = ci_scenario();  // frictional grains and walls
  const SceneSetup setup = build_scene(s, "");
  Simulation run(s.model(), setup.bodies, setup.has_tracer, 1);
  run.run(300);
  const EngineState saved = run.snapshot();
  // A plain resume keeps every spring.
  {
    const EngineState again = Simulation::restore(s.model(), saved, setup.has_tracer, 1).snapshot();
    ASSERT_EQ(again.springs.size(), saved.springs.size());
    EXPECT_EQ(std::memcmp(again.wall_spring_bottom.data(), saved.wall_spring_bottom.data(),
                          saved.wall_spring_bottom.size() * sizeof(double)), 0);
    EXPECT_EQ(std::memcmp(again.wall_spring_top.data(), saved.wall_spring_top.data(),
                          saved.wall_spring_top.size() * sizeof(double)), 0);
  }
  // Stale springs: on a grain in the middle of the box at both walls, and on candidate pairs
  // that are apart, one of them sharing a vector of eight with touching pairs.
  EngineState stale = saved;
  const Bodies& b = run.bodies();
  std::uint32_t middle = 0;
  for (std::uint32_t i = 1; i < b.size() && middle == 0; ++i)
    if (std::fabs(b.y[i] - 0.5 * s.model().box_y) < 3.0) middle = i;
  ASSERT_NE(middle, 0u);
  stale.wall_spring_bottom[middle] = 0.3;
  stale.wall_spring_top[middle] = -0.2;
  // The pairs of the list a restore builds (at run.skin; the run's may be wider).
  const Simulation probe = Simulation::restore(s.model(), saved, setup.has_tracer, 1);
  const ContactList& c = probe.contacts();
  std::vector<TangentialSpring> added;
  bool beside_a_touching_pair = false;
  for (std::size_t k = 0; k < c.size() && added.size() < 40; ++k) {
    if (c.touching[k] & 1u) continue;
    added.push_back({c.first[k], c.second[k], 0.01 * static_cast<double>(added.size() + 1)});
    for (std::size_t q = k / 8 * 8; q < std::min(c.size(), k / 8 * 8 + 8); ++q)
      beside_a_touching_pair = beside_a_touching_pair || (c.touching[q] & 1u);
  }
  ASSERT_EQ(added.size(), 40u);
  ASSERT_TRUE(beside_a_touching_pair) << "no stale spring shares a vector of eight with a touching pair";
  for (const TangentialSpring& t : added) stale.springs.push_back(t);
  std::sort(stale.springs.begin(), stale.springs.end(), [](const TangentialSpring& x, const TangentialSpring& y) {
    return std::pair{x.first, x.second} < std::pair{y.first, y.second};
  });
  Simulation dropped = Simulation::restore(s.model(), stale, setup.has_tracer, 1);
  const EngineState now = dropped.snapshot();
  EXPECT_EQ(now.wall_spring_bottom[middle], 0.0);
  EXPECT_EQ(now.wall_spring_top[middle], 0.0);
  EXPECT_EQ(now.springs.size(), saved.springs.size()) << "the springs on pairs apart are dropped";
  // So the state steps as the saved one does, with every kernel.
  Simulation reference = Simulation::restore(s.model(), saved, setup.has_tracer, 1);
  reference.run(400);
  for (const PairKernel kernel : {PairKernel::scalar, PairKernel::avx2, PairKernel::avx512}) {
    Simulation sim = Simulation::restore(s.model(), stale, setup.has_tracer, 1);
    sim.set_pair_kernel(kernel);
    sim.run(400);
    EXPECT_EQ(sim.state_digest(), reference.state_digest()) << pair_kernel_name(kernel);
  }
}
