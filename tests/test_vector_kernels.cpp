// The vector kernels (the AVX2 and AVX-512 pair loops, the AVX-512 kick-drift) and the pair
// ring are bitwise the scalar loops and the pair buffers: the same IEEE operations lane by
// lane, and the same values kept elsewhere (ARCHITECTURE.md's determinism promises).
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "engine/simulation.hpp"
#include "checkpoint/scenario.hpp"
#include "tests/determinism_scenes.hpp"
#include "tools/src/scene_setup.hpp"

using namespace dragsim;

namespace {

// The vector kernels present on this CPU (AVX2: the pair loop; AVX-512: the pair loop and
// the kick-drift), each of which must be bitwise the scalar loops.
std::vector<PairKernel> vector_kernels() {
  std::vector<PairKernel> kernels;
  if (cpu_has_avx2()) kernels.push_back(PairKernel::avx2);
  if (cpu_has_avx512()) kernels.push_back(PairKernel::avx512);
  return kernels;
}

}  // namespace

// The vector loops perform the scalar loops' IEEE operations lane by lane, so they must
// agree to the bit: states, contact changes and the per-pair forces of force chains, step
// by step, in every CI scene and with the normal force clipped. The vector engine asks for
// the pair arrays ahead (the path of large scenes) as well.
TEST(Determinism, VectorPairLoopIsBitwiseTheScalarLoop) {
  if (vector_kernels().empty()) GTEST_SKIP() << "this CPU has no AVX2: only the scalar loops run here";
  std::vector<std::pair<std::string, std::vector<std::string>>> scenes;
  for (const CiScene& scene : ci_scenes()) scenes.push_back({scene.name, scene.overrides});
  scenes.push_back({"clipped normal force", {"contact.clip_normal=true"}});
  for (const PairKernel kernel : vector_kernels())
  for (const auto& [scene_name, overrides] : scenes) {
    const std::string name = scene_name + " (" + pair_kernel_name(kernel) + ")";
    const Scenario s = ci_scenario(overrides);
    const SceneSetup setup = build_scene(s, "");
    Simulation scalar(s.model(), setup.bodies, setup.has_tracer, 1);
    Simulation vector(s.model(), setup.bodies, setup.has_tracer, 2);
    scalar.set_pair_kernel(PairKernel::scalar);
    vector.set_pair_kernel(kernel);
    vector.set_pair_prefetch_from(0);
    ASSERT_EQ(vector.pair_kernel(), kernel);
    std::vector<ContactChange> a, b;
    std::vector<ChainContact> ca, cb;
    long changes = 0;
    for (int k = 1; k <= 2000; ++k) {
      scalar.step();
      vector.step();
      scalar.contact_changes(a);
      vector.contact_changes(b);
      ASSERT_TRUE(same_changes(a, b)) << name << ", step " << k;
      changes += a.size();
      if (k % 100 == 0) {
        ASSERT_EQ(scalar.state_digest(), vector.state_digest()) << name << ", step " << k;
        scalar.force_chain(ca);
        vector.force_chain(cb);
        ASSERT_EQ(ca.size(), cb.size());
        for (std::size_t e = 0; e < ca.size(); ++e) {
          ASSERT_EQ(ca[e].normal_force, cb[e].normal_force) << name << ", step " << k;
          ASSERT_EQ(ca[e].tangential_force, cb[e].tangential_force) << name << ", step " << k;
        }
      }
    }
    EXPECT_GT(changes, 10) << name << ": contacts must form and break";
  }
}

// The pair ring (engine/pair_ring.cpp) moves where one thread keeps its pair forces during a
// pass, never a value. It is on from 131072 bodies; here it is turned on for the CI scenes,
// with chunks of one and three blocks (so that some pairs' second bodies lie past the next
// chunk, the ring's runs, and the ring wraps many times a pass), list rebuilds every few
// dozen steps, advances of several steps (whose last pass copies the forces out for the
// observables) and single steps, every kernel; then the engine leaves the ring (two
// threads) and must go on as the other. It fails when a run pair's force is taken from the
// ring, or a pair apart keeps another pair's force in its slot.
TEST(Determinism, PairRingIsBitwiseThePairBuffers) {
  std::vector<PairKernel> kernels = vector_kernels();
  kernels.push_back(PairKernel::scalar);
  for (const CiScene& scene : ci_scenes())
    for (const PairKernel kernel : kernels) {
      const std::string name = std::string(scene.name) + " (" + pair_kernel_name(kernel) + ")";
      const Scenario s = rebuilding_scenario(scene);
      const SceneSetup setup = build_scene(s, "");
      Simulation buffers(s.model(), setup.bodies, setup.has_tracer, 1);
      Simulation ring(s.model(), setup.bodies, setup.has_tracer, 1);
      for (Simulation* sim : {&buffers, &ring}) {
        sim->set_pair_kernel(kernel);
        sim->list_contact_changes(true);
      }
      buffers.set_pair_ring_from(1L << 40);
      ASSERT_FALSE(buffers.pair_ring_on());
      ring.set_pass_chunk(1);
      ring.set_pair_ring_from(0);
      ASSERT_TRUE(ring.pair_ring_on()) << name;
      const long rebuilds = ring.contacts().rebuild_count();
      std::vector<ContactChange> a, b;
      std::vector<ChainContact> ca, cb;
      std::vector<WallContact> wa, wb;
      auto same_now = [&](const std::string& when) {
        EXPECT_EQ(buffers.state_digest(), ring.state_digest()) << name << ", " << when;
        buffers.force_chain(ca);
        ring.force_chain(cb);
        ASSERT_EQ(ca.size(), cb.size()) << name << ", " << when;
        for (std::size_t e = 0; e < ca.size(); ++e) {
          ASSERT_EQ(ca[e].normal_force, cb[e].normal_force) << name << ", " << when;
          ASSERT_EQ(ca[e].tangential_force, cb[e].tangential_force) << name << ", " << when;
        }
        buffers.wall_contacts(wa);
        ring.wall_contacts(wb);
        ASSERT_EQ(wa.size(), wb.size()) << name << ", " << when;
        for (std::size_t e = 0; e < wa.size(); ++e) {
          ASSERT_EQ(wa[e].normal_force, wb[e].normal_force) << name << ", " << when;
          ASSERT_EQ(wa[e].tangential_force, wb[e].tangential_force) << name << ", " << when;
        }
      };
      ASSERT_GT(ring.pair_ring_runs(), 0u) << name;
      ASSERT_LT(ring.pair_ring_slots(), static_cast<long>(ring.contacts().size()) / 2) << name << ": the ring must wrap";
      // Advances that end with their kick pending (a last pass of forces alone) and
      // complete ones, sampled or not, and single steps.
      auto advance_both = [&](long steps, StepEnd end, long sample_every) {
        buffers.advance(steps, end, sample_every);
        ring.advance(steps, end, sample_every);
        buffers.contact_changes(a);
        ring.contact_changes(b);
        return same_changes(a, b);
      };
      for (int k = 1; k <= 100; ++k) {
        if (k == 50) {
          ring.set_pass_chunk(3);  // the slots follow the chunks
          ASSERT_TRUE(ring.pair_ring_on());
        }
        const std::string when = "advance " + std::to_string(k);
        if (k % 4 == 0) {
          ASSERT_TRUE(advance_both(1, StepEnd::complete, 1)) << name << ", " << when;
        } else if (k % 4 == 2) {  // the forces read after a pass of forces alone
          ASSERT_TRUE(advance_both(7, StepEnd::kick_pending, 0)) << name << ", " << when;
          buffers.complete_kick();
          ring.complete_kick();
        } else {
          ASSERT_TRUE(advance_both(7, StepEnd::kick_pending, 0)) << name << ", " << when;
          ASSERT_TRUE(advance_both(6, StepEnd::complete, k % 2)) << name << ", " << when;
        }
        same_now(when);
      }
      EXPECT_GT(ring.contacts().rebuild_count(), rebuilds + 2) << name << ": the list must be rebuilt";
      ring.set_threads(2);  // a team has no ring: the incidence must hold pair indices again
      ASSERT_FALSE(ring.pair_ring_on());
      for (int k = 1; k <= 5; ++k) ASSERT_TRUE(advance_both(7, StepEnd::complete, 0)) << name;
      same_now("after leaving the ring");
      ring.set_threads(1);  // and back
      ASSERT_TRUE(ring.pair_ring_on());
      for (int k = 1; k <= 5; ++k) ASSERT_TRUE(advance_both(7, StepEnd::complete, 0)) << name;
      same_now("back in the ring");
    }
}

namespace {
// A hand-built scene (no tracer) stepped with the scalar loops and with `kernel`, one thread
// each: it must start with at least `touching` touching pairs, and the digests must agree at
// every step and end finite.
::testing::AssertionResult kernel_matches_scalar(const Model& m, const Bodies& b, PairKernel kernel, long touching,
                                                 int steps) {
  Simulation scalar(m, b, false, 1), vector(m, b, false, 1);
  scalar.set_pair_kernel(PairKernel::scalar);
  vector.set_pair_kernel(kernel);
  if (vector.pair_kernel() != kernel) return ::testing::AssertionFailure() << "kernel " << pair_kernel_name(kernel) << " not taken";
  if (scalar.touching_pairs() < touching)
    return ::testing::AssertionFailure() << scalar.touching_pairs() << " touching pairs, fewer than " << touching;
  for (int k = 1; k <= steps; ++k) {
    scalar.step();
    vector.step();
    if (scalar.state_digest() != vector.state_digest())
      return ::testing::AssertionFailure() << pair_kernel_name(kernel) << " differs from scalar at step " << k;
  }
  if (!std::isfinite(vector.kinetic_energy())) return ::testing::AssertionFailure() << "the energy is not finite";
  return ::testing::AssertionSuccess();
}
}  // namespace

// Corner cases of the vector loop, on a hand-built scene: two grains on the same centre
// (no normal: pushed along +x), pairs across the periodic seams in x and y, a grain alone,
// and pair counts that leave a scalar tail.
TEST(Determinism, VectorPairLoopCornerCasesMatchTheScalarLoop) {
  if (vector_kernels().empty()) GTEST_SKIP() << "this CPU has no AVX2: only the scalar loops run here";
  for (const PairKernel kernel : vector_kernels()) {
    SCOPED_TRACE(pair_kernel_name(kernel));
    Model m;
    m.box_x = 20;
    m.box_y = 20;
    m.y_boundary = YBoundary::periodic;
    m.rolling_resistance = 0.0;
    Bodies b;
    b.add(5.0, 5.0, 1.0, 1.0);
    b.add(5.0, 5.0, 1.0, 1.0);      // same centre as the first
    b.add(0.2, 10.0, 1.0, 1.0);     // touches the next one across x = 0
    b.add(19.5, 10.0, 1.4, 1.96);
    b.add(10.0, 0.1, 1.0, 1.0);     // touches the next one across y = 0
    b.add(10.0, 19.3, 1.4, 1.96);
    b.add(15.0, 15.0, 1.0, 1.0);    // alone
    b.add(12.0, 12.0, 1.0, 1.0);
    b.add(12.9, 12.1, 1.0, 1.0);
    for (std::size_t i = 0; i < b.size(); ++i) {
      b.vx[i] = 0.01 * static_cast<double>(i % 3) - 0.01;
      b.vy[i] = 0.007 * static_cast<double>(i % 2);
      b.omega[i] = 0.003 * static_cast<double>(i);
    }
    EXPECT_TRUE(kernel_matches_scalar(m, b, kernel, 4, 3000));
  }
}

// The AVX-512 pair loop loads the first bodies of eight pairs in one go when they lie within
// eight bodies in a row, and one by one otherwise: a chain of touching grains (pairs (k, k+1):
// packed), then separate touching pairs (first ids two apart: spread), and pairs whose first
// bodies are the last eight (the packed load would pass the end), against the scalar loop.
TEST(Determinism, VectorPairLoopPackedAndSpreadFirstBodiesMatchTheScalarLoop) {
  if (!cpu_has_avx512()) GTEST_SKIP() << "this CPU has no AVX-512";
  Model m;
  m.box_x = 200;
  m.box_y = 40;
  m.y_boundary = YBoundary::periodic;
  m.rolling_resistance = 0.0;
  Bodies b;
  for (int k = 0; k < 40; ++k) b.add(2.0 + 0.95 * k, 5.0, 1.0, 1.0);  // a chain: packed
  for (int k = 0; k < 60; ++k) b.add(50.0 + 2.5 * (k / 2) + 0.9 * (k % 2), 15.0 + 0.1 * (k % 2), 1.0, 1.0);  // pairs
  for (int k = 0; k < 12; ++k) b.add(150.0 + 0.95 * k, 30.0, 1.0, 1.0);  // a chain at the end of the ids
  for (std::size_t i = 0; i < b.size(); ++i) {
    b.vx[i] = 0.01 * static_cast<double>(i % 5) - 0.02;
    b.vy[i] = 0.005 * static_cast<double>(i % 3) - 0.005;
    b.omega[i] = 0.002 * static_cast<double>(i % 7);
  }
  EXPECT_TRUE(kernel_matches_scalar(m, b, PairKernel::avx512, 60, 2000));
}

// Corner cases of the AVX-512 kick-drift: bodies crossing both periodic seams in both
// directions (the image counters), plate friction that stops slow bodies and slows fast
// ones, a tracer whose velocity is prescribed (inv_mass 0: the plate skips it) at body 0
// (not a grain: left out of the fastest speed), body counts that leave a scalar tail, the
// steps split with kick_pending and with two and three threads; and a scene with more kick
// classes than the vector loop holds (it falls back to the scalar loop).
TEST(Determinism, VectorKickDriftCornerCasesMatchTheScalarLoop) {
  if (!cpu_has_avx512()) GTEST_SKIP() << "this CPU has no AVX-512: the kick-drift runs scalar here";
  for (const int polydisperse : {0, 1}) {
    for (const double plate : {0.0, 0.3}) {
      SCOPED_TRACE("plate mu " + std::to_string(plate) + (polydisperse ? ", 20 kick classes" : ", 3 kick classes"));
      Model m;
      m.box_x = 30;
      m.box_y = 30;
      m.y_boundary = YBoundary::periodic;
      m.plate_friction = plate;
      m.tracer_drive = TracerDrive::velocity;
      m.tracer_velocity = 0.4;
      m.dt = 0.02;       // 60 time units in 3000 steps: grains at 0.25 cross the seams
      m.gravity = 0.01;  // mu g = 0.003: grains slower than about 0.18 come to rest
      Bodies b;
      b.add(15.0, 15.0, 3.0, 9.0);  // the tracer, pulled along -x at 0.4: it crosses x = 0
      for (int k = 0; k < 140; ++k) {  // a loose lattice: 8 x 18 sites, 4 left out (a tail)
        const double d = polydisperse ? 0.8 + 0.02 * (k % 20) : (k % 3 ? 1.0 : 1.4);
        b.add(1.0 + 1.7 * (k % 18), 1.0 + 3.6 * (k / 18), d, d * d);
        b.vx.back() = 0.05 * ((k * 7) % 11 - 5);   // some fast, some below mu g dt / 2
        b.vy.back() = 0.04 * ((k * 5) % 13 - 6);
        b.omega.back() = 0.01 * (k % 7);
      }
      const long n = static_cast<long>(b.size());
      Simulation scalar(m, b, true, 1), vector(m, b, true, 2);
      scalar.set_pair_kernel(PairKernel::scalar);
      vector.set_pair_kernel(PairKernel::avx512);
      ASSERT_EQ(vector.pair_kernel(), PairKernel::avx512);
      long wraps = 0;
      std::vector<std::int32_t> last_x(static_cast<std::size_t>(n), 0), last_y(static_cast<std::size_t>(n), 0);
      for (int k = 1; k <= 3000; ++k) {
        if (k == 1000) vector.set_threads(3);
        if (k % 7 == 0) {
          scalar.advance(3, StepEnd::kick_pending);
          vector.advance(3, StepEnd::kick_pending);
        }
        scalar.step();
        vector.step();
        ASSERT_EQ(scalar.state_digest(), vector.state_digest()) << "step " << k;
        const Bodies& now = vector.bodies();
        for (long i = 0; i < n; ++i) {
          const auto u = static_cast<std::size_t>(i);
          wraps += (now.image_x[u] != last_x[u]) + (now.image_y[u] != last_y[u]);
          last_x[u] = now.image_x[u];
          last_y[u] = now.image_y[u];
        }
      }
      EXPECT_GT(wraps, 20) << "bodies must cross the periodic seams";
      if (plate > 0.0) {
        long resting = 0;
        for (long i = 1; i < n; ++i) resting += vector.bodies().vx[static_cast<std::size_t>(i)] == 0.0;
        EXPECT_GT(resting, 10) << "the plate must stop some grains";
      }
    }
  }
}

