// The AVX-512 kick-drift against a scalar copy of the engine's loop (kick_body and the drift
// in engine/kick_body.hpp), on hand-made arrays: every array and the returned largest v^2
// must be bitwise the same. The vector loop takes whole groups of eight, the scalar copy the
// rest, as Simulation::kick_drift splits a share. The engine's own tests compare whole states; this one also sees
// the returned speed, which only moves the Verlet-skin bound and so never shows in a state.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <vector>

#include "engine/kick_drift.hpp"
#include "engine/pair_forces.hpp"

using namespace dragsim;

namespace {

struct Arrays {
  std::vector<double> x, y, vx, vy, omega, fx, fy, torque;
  std::vector<std::int32_t> image_x, image_y;
  std::vector<std::uint32_t> kind;
};

// kick_body (engine/kick_body.hpp) written out: one half-kick of body i; returns the
// plate's x-force.
template <bool Plate>
double scalar_kick(Arrays& b, long i, const KickFactors& f, const KickDriftArgs& a) {
  b.omega[i] = b.omega[i] * f.spin_decay + b.torque[i] * f.spin_gain;
  double vx = b.vx[i] + a.h * b.fx[i] * f.inv_mass;
  double vy = b.vy[i] + a.h * b.fy[i] * f.inv_mass;
  double plate_x = 0.0;
  if (Plate && f.inv_mass != 0.0) {
    const double speed = std::sqrt(vx * vx + vy * vy);
    const double pred_x = vx;
    if (speed <= a.plate_dv) {
      vx = 0.0;
      vy = 0.0;
    } else {
      const double scale = a.plate_dv / speed;
      vx -= scale * vx;
      vy -= scale * vy;
    }
    plate_x = f.mass * (vx - pred_x) / a.h;
  }
  b.vx[i] = vx;
  b.vy[i] = vy;
  return plate_x;
}

// Simulation::kick_drift's scalar loop, written out from engine/kick_body.hpp.
template <bool Plate, bool Finish>
double scalar_kick_drift(Arrays& b, const std::vector<KickFactors>& factors, const KickDriftArgs& a, long begin, long end,
                         long first_grain) {
  double fastest = 0.0;
  for (long i = begin; i < end; ++i) {
    const KickFactors& f = factors[b.kind[i]];
    if (Finish) scalar_kick<Plate>(b, i, f, a);
    scalar_kick<Plate>(b, i, f, a);
    const double vx = b.vx[i], vy = b.vy[i];
    double x = b.x[i] + a.dt * vx;
    if (x >= a.lx) { x -= a.lx; ++b.image_x[i]; }
    else if (x < 0.0) { x += a.lx; --b.image_x[i]; }
    b.x[i] = x;
    double y = b.y[i] + a.dt * vy;
    if (a.periodic_y) {
      if (y >= a.ly) { y -= a.ly; ++b.image_y[i]; }
      else if (y < 0.0) { y += a.ly; --b.image_y[i]; }
    }
    b.y[i] = y;
    if (i >= first_grain) fastest = std::max(fastest, vx * vx + vy * vy);
  }
  return fastest;
}

KickDriftArgs args_for(Arrays& b, const std::vector<KickFactors>& factors, bool periodic_y, double plate_dv) {
  return {b.x.data(), b.y.data(), b.vx.data(), b.vy.data(), b.omega.data(), b.fx.data(), b.fy.data(), b.torque.data(),
          b.image_x.data(), b.image_y.data(), b.kind.data(), factors.data(), static_cast<int>(factors.size()),
          0.01, 0.02, 10.0, 8.0, plate_dv, periodic_y, true, static_cast<long>(b.kind.size())};
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

// The scalar copy's and the vector loop's bodies and largest v^2, bit for bit.
void expect_same_kick_drift(const Arrays& scalar, const Arrays& vector, double want, double got) {
  std::uint64_t w, g;
  std::memcpy(&w, &want, 8);
  std::memcpy(&g, &got, 8);
  EXPECT_EQ(w, g) << "largest v^2: " << want << " against " << got;
  EXPECT_TRUE(same_bits(scalar.x, vector.x));
  EXPECT_TRUE(same_bits(scalar.y, vector.y));
  EXPECT_TRUE(same_bits(scalar.vx, vector.vx));
  EXPECT_TRUE(same_bits(scalar.vy, vector.vy));
  EXPECT_TRUE(same_bits(scalar.omega, vector.omega));
  EXPECT_EQ(scalar.image_x, vector.image_x);
  EXPECT_EQ(scalar.image_y, vector.image_y);
}

// 61 bodies with 8 classes (the most the registers hold; class 7 is a prescribed body with
// inv_mass 0), positions on and across both seams (x == lx, x just below 0), speeds exactly
// at the plate's stopping speed, a NaN force, and body 0 (the tracer) the fastest.
Arrays make_bodies(std::vector<KickFactors>& factors, double plate_dv) {
  factors.clear();
  for (int c = 0; c < 8; ++c)
    factors.push_back({c == 7 ? 0.0 : 1.0 / (1.0 + 0.3 * c), 1.0 + 0.3 * c, 0.9 - 0.05 * c, 0.003 * (c + 1)});
  Arrays b;
  const long n = 61;
  for (long i = 0; i < n; ++i) {
    b.x.push_back(i % 5 == 0 ? 10.0 : (i % 5 == 1 ? -1e-18 : 0.17 * i));  // 10.0 == lx: wraps to 0
    b.y.push_back(i % 4 == 0 ? 7.9999 : 0.13 * i);
    b.vx.push_back(0.5 * std::sin(1.3 * i));
    b.vy.push_back(-0.4 * std::cos(0.7 * i));
    b.omega.push_back(0.01 * i);
    b.fx.push_back(3.0 * std::cos(2.1 * i));
    b.fy.push_back(-2.0 * std::sin(0.9 * i));
    b.torque.push_back(0.2 * std::sin(1.7 * i));
    b.image_x.push_back(static_cast<std::int32_t>(i % 3) - 1);
    b.image_y.push_back(0);
    b.kind.push_back(static_cast<std::uint32_t>(i % 8));
  }
  b.vx[0] = 5.0;  // the tracer: faster than every grain, so a mask that counts it shows
  b.kind[0] = 7;
  for (long i : {9L, 17L, 33L}) {  // at rest with no force: speed 0 <= plate_dv
    b.vx[i] = b.vy[i] = b.fx[i] = b.fy[i] = 0.0;
  }
  // Exactly the stopping speed after one half-kick with no force (speed == plate_dv).
  b.vx[25] = plate_dv;
  b.vy[25] = 0.0;
  b.fx[25] = b.fy[25] = 0.0;
  b.fx[41] = std::numeric_limits<double>::quiet_NaN();
  return b;
}

template <bool Plate, bool Finish>
void compare(long begin, long end, long first_grain, bool periodic_y) {
  const double plate_dv = Plate ? 0.004 : 0.0;
  std::vector<KickFactors> factors;
  Arrays scalar = make_bodies(factors, plate_dv), vector = scalar;
  const KickDriftArgs sa = args_for(scalar, factors, periodic_y, plate_dv);
  const KickDriftArgs va = args_for(vector, factors, periodic_y, plate_dv);
  const double want = scalar_kick_drift<Plate, Finish>(scalar, factors, sa, begin, end, first_grain);
  const long groups_end = begin + (end - begin) / 8 * 8;
  const double got = std::max(kick_drift_avx512<Plate, Finish>(va, begin, groups_end, first_grain),
                              scalar_kick_drift<Plate, Finish>(vector, factors, va, groups_end, end, first_grain));
  expect_same_kick_drift(scalar, vector, want, got);
}

}  // namespace

TEST(KickDrift, VectorLoopIsBitwiseTheScalarLoopOnHandMadeBodies) {
  if (!cpu_has_avx512()) GTEST_SKIP() << "this CPU has no AVX-512: the kick-drift runs scalar here";
  // Ranges: all (with the tracer left out of the speed), an odd start, tails of 1 to 7
  // (taken by the scalar copy), no whole group at all.
  const long ranges[][3] = {{0, 61, 1}, {0, 61, 0}, {3, 61, 1}, {0, 9, 1}, {8, 15, 1}, {5, 6, 1}, {16, 16, 1}};
  for (const auto& r : ranges)
    for (const bool periodic_y : {false, true}) {
      SCOPED_TRACE("bodies [" + std::to_string(r[0]) + ", " + std::to_string(r[1]) + "), first grain " +
                   std::to_string(r[2]) + (periodic_y ? ", periodic y" : ", walls"));
      compare<false, false>(r[0], r[1], r[2], periodic_y);
      compare<false, true>(r[0], r[1], r[2], periodic_y);
      compare<true, false>(r[0], r[1], r[2], periodic_y);
      compare<true, true>(r[0], r[1], r[2], periodic_y);
    }
}

// The hand-made bodies do reach the branches the comparison is about.
TEST(KickDrift, HandMadeBodiesReachEveryBranch) {
  std::vector<KickFactors> factors;
  Arrays b = make_bodies(factors, 0.004);
  const KickDriftArgs a = args_for(b, factors, true, 0.004);
  const Arrays before = b;
  const double fastest = scalar_kick_drift<true, false>(b, factors, a, 0, 61, 1);
  long stopped = 0, wrapped_up = 0, wrapped_down = 0;
  for (long i = 1; i < 61; ++i) {
    stopped += b.vx[i] == 0.0 && b.vy[i] == 0.0 && factors[b.kind[i]].inv_mass != 0.0;
    wrapped_up += b.image_x[i] > before.image_x[i];
    wrapped_down += b.image_x[i] < before.image_x[i];
  }
  EXPECT_GE(stopped, 4) << "bodies at rest and the one at exactly the stopping speed stop";
  EXPECT_GT(wrapped_up, 0);
  EXPECT_GT(wrapped_down, 0);
  EXPECT_TRUE(std::isnan(b.vx[41])) << "the NaN force reaches its body";
  EXPECT_LT(fastest, 25.0) << "the tracer (v = 5) is not a grain";
}

TEST(KickDrift, VectorLoopRefusesARangeOfPartGroups) {
  if (!cpu_has_avx512()) GTEST_SKIP() << "this CPU has no AVX-512: the kick-drift runs scalar here";
  std::vector<KickFactors> factors;
  Arrays b = make_bodies(factors, 0.0);
  const KickDriftArgs a = args_for(b, factors, true, 0.0);
  EXPECT_THROW((kick_drift_avx512<false, false>(a, 0, 13, 1)), std::invalid_argument);
}

// Without spins (KickDriftArgs::spins false, for a scene whose omegas and torques stay +0)
// the vector loop neither reads nor writes omega and torque: with both +0 it gives the
// scalar loop's bits, and NaNs put in their arrays afterwards are neither read (they would
// reach v through nothing, but omega through the kick) nor overwritten.
TEST(KickDrift, WithoutSpinsTheVectorLoopLeavesOmegaAndTorqueAlone) {
  if (!cpu_has_avx512()) GTEST_SKIP() << "this CPU has no AVX-512: the kick-drift runs scalar here";
  for (const double plate_dv : {0.0, 0.004}) {
    std::vector<KickFactors> factors;
    Arrays scalar = make_bodies(factors, plate_dv);
    std::fill(scalar.omega.begin(), scalar.omega.end(), 0.0);
    std::fill(scalar.torque.begin(), scalar.torque.end(), 0.0);
    Arrays vector = scalar;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    std::fill(vector.omega.begin(), vector.omega.end(), nan);
    std::fill(vector.torque.begin(), vector.torque.end(), nan);
    const KickDriftArgs sa = args_for(scalar, factors, true, plate_dv);
    KickDriftArgs va = args_for(vector, factors, true, plate_dv);
    va.spins = false;
    // With the pending kick first for the plate, without it otherwise.
    const double want = plate_dv > 0.0 ? scalar_kick_drift<true, true>(scalar, factors, sa, 0, 56, 1)
                                       : scalar_kick_drift<false, false>(scalar, factors, sa, 0, 56, 1);
    const double got = plate_dv > 0.0 ? kick_drift_avx512<true, true>(va, 0, 56, 1)
                                      : kick_drift_avx512<false, false>(va, 0, 56, 1);
    EXPECT_EQ(std::memcmp(&want, &got, 8), 0) << "largest v^2: " << want << " against " << got;
    scalar.x.resize(56), scalar.y.resize(56), scalar.vx.resize(56), scalar.vy.resize(56);
    for (auto* v : {&vector.x, &vector.y, &vector.vx, &vector.vy}) v->resize(56);
    EXPECT_TRUE(same_bits(scalar.x, vector.x));
    EXPECT_TRUE(same_bits(scalar.y, vector.y));
    EXPECT_TRUE(same_bits(scalar.vx, vector.vx));
    EXPECT_TRUE(same_bits(scalar.vy, vector.vy));
    for (long i = 0; i < 56; ++i) {
      ASSERT_EQ(std::bit_cast<std::uint64_t>(scalar.omega[i]), 0u) << "the full kick keeps omega +0: body " << i;
      ASSERT_TRUE(std::isnan(vector.omega[i])) << "omega written: body " << i;
      ASSERT_TRUE(std::isnan(vector.torque[i])) << "torque written: body " << i;
    }
  }
}

namespace {

// A sampled step's scalar reference (Simulation::half_kick's kick_body and its products for
// the sums, then kick_drift<Plate, false>): each body's m v and plate x-force between the
// kicks, as engine/kick_body.hpp computes them.
template <bool Plate>
void scalar_sampled(Arrays& b, const std::vector<KickFactors>& factors, const KickDriftArgs& a, long begin, long end,
                    std::vector<double>& mx, std::vector<double>& my, std::vector<double>& plate) {
  for (long i = begin; i < end; ++i) {
    const KickFactors& f = factors[b.kind[i]];
    const auto at = static_cast<std::size_t>(i - begin);
    plate[at] = scalar_kick<Plate>(b, i, f, a);
    mx[at] = f.mass * b.vx[i];
    my[at] = f.mass * b.vy[i];
  }
}

template <bool Plate>
void compare_sampled(long begin, long end, bool periodic_y) {
  const double plate_dv = Plate ? 0.004 : 0.0;
  std::vector<KickFactors> factors;
  Arrays scalar = make_bodies(factors, plate_dv), vector = scalar;
  const long n = end - begin;
  std::vector<double> want_mx(n), want_my(n), want_plate(n);
  const KickDriftArgs sa = args_for(scalar, factors, periodic_y, plate_dv);
  scalar_sampled<Plate>(scalar, factors, sa, begin, end, want_mx, want_my, want_plate);
  const double want = scalar_kick_drift<Plate, false>(scalar, factors, sa, begin, end, 1);
  // The scratch holds garbage where nothing is written: a lane left out would show.
  std::vector<double> mx(n, -7.0), my(n, -7.0), plate(n, Plate ? -7.0 : 0.0);
  KickDriftArgs va = args_for(vector, factors, periodic_y, plate_dv);
  va.momentum_x = mx.data();
  va.momentum_y = my.data();
  va.plate_fx = Plate ? plate.data() : nullptr;
  va.sample_from = begin;
  const double got = sampled_kick_drift_avx512<Plate>(va, begin, end, 1);
  expect_same_kick_drift(scalar, vector, want, got);
  EXPECT_TRUE(same_bits(want_mx, mx)) << "m vx between the kicks";
  EXPECT_TRUE(same_bits(want_my, my)) << "m vy between the kicks";
  if (Plate) {
    EXPECT_TRUE(same_bits(want_plate, plate)) << "the plate's x-force of the first kick";
  }
}

}  // namespace

// A sampled step's vector pass (engine/half_kick.cpp) does both kicks and the drift at once
// and leaves the first kick's products for the sample's sums: the state and the products
// must be bitwise those of the two scalar loops, with plate friction (bodies that stop, one
// at exactly the stopping speed, a prescribed one whose force is +0) and without.
TEST(KickDrift, SampledVectorLoopIsBitwiseTheHalfKickThenTheKickDrift) {
  if (!cpu_has_avx512()) GTEST_SKIP() << "this CPU has no AVX-512: the kick-drift runs scalar here";
  const long ranges[][2] = {{8, 56}, {16, 24}, {3, 59}};
  for (const auto& r : ranges)
    for (const bool periodic_y : {false, true}) {
      SCOPED_TRACE("bodies [" + std::to_string(r[0]) + ", " + std::to_string(r[1]) + ")" +
                   (periodic_y ? ", periodic y" : ", walls"));
      compare_sampled<false>(r[0], r[1], periodic_y);
      compare_sampled<true>(r[0], r[1], periodic_y);
    }
  // The plate's force is there to be seen: some bodies lose speed to it, and the
  // prescribed class's force is +0.
  std::vector<KickFactors> factors;
  Arrays b = make_bodies(factors, 0.004);
  std::vector<double> mx(48), my(48), plate(48);
  KickDriftArgs a = args_for(b, factors, true, 0.004);
  scalar_sampled<true>(b, factors, a, 8, 56, mx, my, plate);
  EXPECT_GT(std::count_if(plate.begin(), plate.end(), [](double p) { return p != 0.0; }), 20);
  for (long i = 8; i < 56; ++i)
    if (b.kind[i] == 7) {
      EXPECT_EQ(std::bit_cast<std::uint64_t>(plate[i - 8]), 0u) << "body " << i;
    }
}
