// Physics validation of the engine against closed forms (MODEL.md). Each test states the
// analytic result it checks and why its tolerance is what it is.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "engine/restitution.hpp"
#include "engine/simulation.hpp"

using namespace dragsim;

namespace {

// A frictionless two-body (or one-body) scene without a tracer, in a roomy periodic box.
Model bare_model(double eta_n = 0.75) {
  Model m;
  m.box_x = 40.0;
  m.box_y = 40.0;
  m.y_boundary = YBoundary::periodic;
  m.normal_damping = eta_n;
  m.tangential_damping = eta_n * 2.0 / 7.0;
  m.grain_friction = 0.0;
  m.wall_friction = 0.0;
  m.rolling_resistance = 0.0;
  return m;
}

// Head-on collision at closing speed 2 v0 (or v0 against a wall); returns the ratio of the
// separation speed to the approach speed once the bodies have parted.
double head_on_restitution(double d1, double d2, double eta_n, double dt) {
  Model m = bare_model(eta_n);
  m.dt = dt;
  Bodies b;
  const double v0 = 0.05;
  const double gap = 0.05;
  b.add(10.0, 20.0, d1, d1 * d1);
  b.add(10.0 + 0.5 * (d1 + d2) + gap, 20.0, d2, d2 * d2);
  b.vx[0] = v0;
  b.vx[1] = -v0;
  Simulation sim(m, std::move(b), false);
  bool touched = false;
  for (int s = 0; s < 200000; ++s) {
    sim.step();
    const auto& x = sim.bodies().x;
    const double overlap = 0.5 * (d1 + d2) - (x[1] - x[0]);
    if (overlap > 0) touched = true;
    if (touched && overlap < -0.01) break;
  }
  EXPECT_TRUE(touched);
  return (sim.bodies().vx[1] - sim.bodies().vx[0]) / (2.0 * v0);
}

double wall_restitution(double d, double eta_n, double dt) {
  Model m = bare_model(eta_n);
  m.y_boundary = YBoundary::walls;
  m.dt = dt;
  Bodies b;
  const double v0 = 0.05;
  b.add(20.0, 0.5 * d + 0.05, d, d * d);
  b.vy[0] = -v0;
  Simulation sim(m, std::move(b), false);
  bool touched = false;
  for (int s = 0; s < 200000; ++s) {
    sim.step();
    const double overlap = 0.5 * d - sim.bodies().y[0];
    if (overlap > 0) touched = true;
    if (touched && overlap < -0.01) break;
  }
  EXPECT_TRUE(touched);
  return sim.bodies().vy[0] / v0;
}

}  // namespace

// MODEL.md's table at eta_n = 0.75 (e = 0.140, 0.196, 0.281). The error of the integrated
// collision has two parts. (1) The dashpot force jumps at the onset (by eta v_app) and at
// separation (by eta v_sep = eta e v_app), and each jump falls inside a step, so its force acts
// up to half a step too long or too short: the relative speed moves by at most
// eta (1 + e) v_app dt / (2 m_eff), so e by eta (1 + e) dt / (2 m_eff). (2) Velocity Verlet's
// error on the oscillation itself is second order, (omega dt)^2 = k dt^2 / m_eff. The bound
// is their sum per pair type and dt, checked at dt = 0.002, 5e-4 and 1e-4 (small-small:
// 1.7e-3, 4.3e-4, 8.6e-5; observed 6e-5 at 0.002, 1.2e-4 at 5e-4 for small-large). A 0.5%
// error in eta_n moves small-small e by about 1.2e-3 and fails the finer two.
TEST(PhysicsRestitution, HeadOnSmallSmallSmallLargeAndWallMatchTheClosedForm) {
  struct Case { const char* name; double d1, d2; bool wall; double table; };
  const Case cases[] = {{"small-small", 1.0, 1.0, false, 0.140},
                        {"small-large", 1.0, 1.4, false, 0.196},
                        {"large-large", 1.4, 1.4, false, 0.276},
                        {"small-wall", 1.0, 0.0, true, 0.281},
                        {"large-wall", 1.4, 0.0, true, 0.418}};
  for (const Case& c : cases) {
    const double m1 = c.d1 * c.d1, m2 = c.d2 * c.d2;
    const double pair_mass = c.wall ? m1 : reduced_mass(m1, m2);
    const double exact = restitution_coefficient(1.0, 0.75, pair_mass);
    EXPECT_NEAR(exact, c.table, 6e-4) << c.name << ": closed form against MODEL.md's 3-digit table";
    for (double dt : {0.002, 0.0005, 0.0001}) {
      const double e = c.wall ? wall_restitution(c.d1, 0.75, dt) : head_on_restitution(c.d1, c.d2, 0.75, dt);
      const double bound = 0.75 * (1.0 + exact) * dt / (2.0 * pair_mass) + dt * dt / pair_mass;
      EXPECT_NEAR(e, exact, bound) << c.name << " at dt " << dt;
    }
  }
}

TEST(PhysicsRestitution, RequestedRestitutionOf092IsReproduced) {
  const double eta = damping_for_restitution(1.0, 0.92, 0.5);
  EXPECT_NEAR(eta, 0.0375, 1e-4);  // MODEL.md table, 3 digits
  // The bound above, eta (1 + e) dt / (2 m_eff) + dt^2 / m_eff: 1.4e-4 + 8e-6 at dt = 0.002.
  EXPECT_NEAR(head_on_restitution(1.0, 1.0, eta, 0.002), 0.92, eta * 1.92 * 0.002 / 1.0 + 0.002 * 0.002 / 0.5);
}

// Frictionless grains with eta = 0 and zeta = 0 conserve energy; velocity Verlet's energy
// error is O(dt^2), so halving dt must cut the largest deviation by about 4 (we accept 3-5:
// contact onsets add a little noise to the ratio).
TEST(PhysicsEnergy, ElasticFrictionlessEnergyErrorScalesAsDtSquared) {
  auto max_energy_error = [](double dt) {
    Model m = bare_model(0.0);
    m.box_x = m.box_y = 12.0;
    m.dt = dt;
    Bodies b;
    // A 8 x 8 lattice of alternating sizes with some initial overlap and velocities.
    std::uint64_t state = 12345;
    auto uniform = [&]() {
      state = state * 6364136223846793005ULL + 1442695040888963407ULL;
      return static_cast<double>(state >> 11) * 0x1.0p-53;
    };
    for (int i = 0; i < 8; ++i)
      for (int j = 0; j < 8; ++j) {
        const double d = (i + j) % 2 ? 1.4 : 1.0;
        b.add(1.5 * i + 0.75, 1.5 * j + 0.75, d, d * d);
        b.vx.back() = 0.2 * (uniform() - 0.5);
        b.vy.back() = 0.2 * (uniform() - 0.5);
      }
    Simulation sim(m, std::move(b), false);
    const double e0 = sim.kinetic_energy() + sim.elastic_energy();
    double worst = 0.0;
    const long steps = static_cast<long>(std::lround(20.0 / dt));
    for (long s = 0; s < steps; ++s) {
      sim.step();
      worst = std::max(worst, std::fabs(sim.kinetic_energy() + sim.elastic_energy() - e0) / e0);
    }
    return worst;
  };
  const double coarse = max_energy_error(0.004), fine = max_energy_error(0.002);
  EXPECT_LT(coarse, 1e-3);
  EXPECT_GT(coarse / fine, 3.0) << "coarse " << coarse << " fine " << fine;
  EXPECT_LT(coarse / fine, 5.0) << "coarse " << coarse << " fine " << fine;
}

namespace {
struct SlidingRun { double v_late, omega_late, worst_coulomb_excess, sliding_ratio; };

// A disk pressed onto the bottom wall by a test-only load, launched sliding at v0 without
// spin (zeta = 0, mu = 0). Records the Coulomb ratio |f_t| / (mu |f_n|) at the wall.
SlidingRun slide_on_wall(double v0) {
  Model m = bare_model(0.75);
  m.y_boundary = YBoundary::walls;
  m.wall_friction = 0.2;
  const double load = 0.01, d = 1.0;
  Bodies b;
  b.add(20.0, 0.5 * d - load, d, d * d);  // at the static overlap of the load
  b.vx[0] = v0;
  Simulation sim(m, std::move(b), false);
  sim.add_external_force(0, 0.0, -load);
  SlidingRun r{0, 0, 0, 0};
  double v_sum = 0, w_sum = 0;
  long n = 0;
  const long steps = 40000;  // 80 tau; sliding lasts about v0 / (3 mu g_eff) = 17 tau
  for (long s = 0; s < steps; ++s) {
    sim.step();
    const Bodies& bb = sim.bodies();
    const double fn = bb.fy[0] + load;  // the wall's normal force
    const double ft = sim.force_balance().wall_x;
    r.worst_coulomb_excess = std::max(r.worst_coulomb_excess, std::fabs(ft) - 0.2 * std::fabs(fn));
    if (s == 100) r.sliding_ratio = std::fabs(ft) / (0.2 * std::fabs(fn));
    if (s >= steps / 2) {
      v_sum += bb.vx[0];
      w_sum += bb.omega[0];
      ++n;
    }
  }
  r.v_late = v_sum / n;
  r.omega_late = w_sum / n;
  return r;
}
}  // namespace

// Sliding to rolling of a uniform disk (I = m R^2 / 2): momentum and angular momentum about
// the contact give v = (2/3) v0. After rolling sets in, the tangential spring k_t rings,
// so we average the late half of the run; 0.5% covers that ringing.
TEST(PhysicsFriction, SlidingDiskOnWallRollsAtTwoThirdsOfItsSpeed) {
  const double v0 = 0.1;
  const SlidingRun r = slide_on_wall(v0);
  EXPECT_NEAR(r.v_late, 2.0 / 3.0 * v0, 0.005 * v0);
  EXPECT_NEAR(r.omega_late * 0.5, -r.v_late, 0.005 * v0) << "rolling without slip: v = -R omega";
}

// The Coulomb limit: |f_t| never exceeds mu |f_n| (beyond rounding), and while sliding
// it equals it exactly.
TEST(PhysicsFriction, TangentialForceObeysTheCoulombLimit) {
  const SlidingRun r = slide_on_wall(0.1);
  EXPECT_LE(r.worst_coulomb_excess, 1e-15);
  EXPECT_NEAR(r.sliding_ratio, 1.0, 1e-12);
}

// Rolling resistance I dw/dt = -zeta w is integrated exactly: w(t) = w0 exp(-zeta t / I).
// At zeta = 447 and dt = 0.002, zeta dt / I = 7.15 for a small grain, where an explicit
// update would blow up; the exact factor keeps w positive and matching to rounding (1e-12).
TEST(PhysicsRotation, SpinDecaysExponentiallyUnderRollingResistanceAtDefaultDt) {
  for (double zeta : {447.0, 0.894}) {
    Model m = bare_model();
    m.rolling_resistance = zeta;
    Bodies b;
    b.add(20.0, 20.0, 1.0, 1.0);
    b.omega[0] = 1.0;
    const double inertia = b.inertia[0];
    Simulation sim(m, std::move(b), false);
    for (int s = 1; s <= 400; ++s) {
      sim.step();
      const double exact = std::exp(-zeta * s * m.dt / inertia);
      const double w = sim.bodies().omega[0];
      ASSERT_GE(w, 0.0) << "the spin must never reverse (zeta " << zeta << ", step " << s << ")";
      if (exact > 1e-300) {
        ASSERT_NEAR(w / exact, 1.0, 1e-12) << "zeta " << zeta << " step " << s;
      }
    }
  }
}

// Plate friction: a grain launched at v0 decelerates at mu g and stops at t = v0 / (mu g)
// (to within one step, the half-kick granularity), then stays exactly at rest.
TEST(PhysicsPlate, GrainStopsAtVOverMuGAndStaysStopped) {
  Model m = bare_model();
  m.plate_friction = 0.5;
  const double v0 = 0.03;
  Bodies b;
  b.add(20.0, 20.0, 1.0, 1.0);
  b.vx[0] = 0.6 * v0;
  b.vy[0] = 0.8 * v0;
  Simulation sim(m, std::move(b), false);
  const double t_stop = v0 / (m.plate_friction * m.gravity);
  long stopped_at = -1;
  for (long s = 0; s < static_cast<long>(2 * t_stop / m.dt); ++s) {
    sim.step();
    const double vx = sim.bodies().vx[0], vy = sim.bodies().vy[0];
    ASSERT_GE(vx, 0.0) << "friction must never reverse the velocity";
    ASSERT_GE(vy, 0.0);
    if (stopped_at < 0 && vx == 0.0 && vy == 0.0) stopped_at = sim.step_count();
    // Direction kept while sliding: the velocity shrinks along itself, (vx, vy) parallel to
    // (0.6, 0.8) up to the rounding of each step's update (a few ulps of v0 per step).
    ASSERT_NEAR(0.8 * vx - 0.6 * vy, 0.0, 4.0 * (s + 1) * std::numeric_limits<double>::epsilon() * v0) << "step " << s;
    if (stopped_at >= 0) {
      ASSERT_EQ(vx * vx + vy * vy, 0.0) << "a stopped grain must stay stopped";
    }
  }
  ASSERT_GE(stopped_at, 0);
  EXPECT_NEAR(stopped_at * m.dt, t_stop, m.dt);
}

// Static friction: a body under a constant force below mu m g stays exactly at rest; above
// it, it accelerates at (F - mu m g) / m (exact per step, so 1e-9 relative).
TEST(PhysicsPlate, HoldsUnderSmallForceAndYieldsAboveTheCoulombForce) {
  for (double factor : {0.5, 2.0}) {
    Model m = bare_model();
    m.plate_friction = 0.5;
    Bodies b;
    b.add(20.0, 20.0, 1.0, 1.0);
    Simulation sim(m, std::move(b), false);
    const double coulomb = m.plate_friction * m.gravity;
    sim.add_external_force(0, factor * coulomb, 0.0);
    sim.run(1000);
    const double v = sim.bodies().vx[0];
    if (factor < 1.0) {
      EXPECT_EQ(v, 0.0);
      EXPECT_EQ(sim.bodies().x[0], 20.0);
    } else {
      EXPECT_NEAR(v, (factor - 1.0) * coulomb * 1000 * m.dt, 1e-9 * v);
    }
  }
}

// The tracer driven at constant velocity keeps it exactly, whatever pushes on it.
TEST(PhysicsTracer, PrescribedVelocityIsKeptAndFixedRotationStaysZero) {
  Model m = bare_model();
  m.tracer_drive = TracerDrive::velocity;
  m.tracer_velocity = 0.1;
  m.tracer_rotation = TracerRotation::fixed;
  m.grain_friction = 0.2;
  Bodies b;
  b.add(20.0, 20.0, 4.0, 16.0);  // tracer
  b.add(16.0, 20.4, 1.0, 1.0);   // a grain in its path, slightly off-axis
  Simulation sim(m, std::move(b), true);
  sim.run(20000);
  EXPECT_EQ(sim.bodies().vx[0], -0.1);
  EXPECT_EQ(sim.bodies().vy[0], 0.0);
  EXPECT_EQ(sim.bodies().omega[0], 0.0);
  EXPECT_LT(sim.bodies().vx[1], -0.05) << "the grain was pushed ahead";
}
