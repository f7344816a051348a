// What a Simulation reports: contact changes and contacts, force chains and wall forces,
// the observables (each a reduction in a fixed order), the samples that the step records
// (record_sample, tracer_part) and its memory.
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "engine/contact_flags.hpp"
#include "engine/pair_sum.hpp"
#include "engine/simulation.hpp"

namespace dragsim {

void Simulation::contact_changes(std::vector<ContactChange>& out) const { contact_changes(step_, out); }

void Simulation::contact_changes(long step, std::vector<ContactChange>& out) const {
  out.clear();
  if (in_step_lists_) {  // the threads' lists from the last advance(), in share (so id) order
    if (step < listed_from_ || step >= listed_from_ + listed_steps_)
      throw std::out_of_range("contact changes of step " + std::to_string(step) + ": the lists hold steps " +
                              std::to_string(listed_from_) + " to " + std::to_string(listed_from_ + listed_steps_ - 1));
    const auto s = static_cast<std::size_t>(step - listed_from_);
    // A list with no end for the step belongs to a thread that OpenMP did not start.
    for (const ChangeList& list : changes_)
      if (s < list.pair_ends.size())
        out.insert(out.end(), list.pairs.begin() + (s == 0 ? 0 : list.pair_ends[s - 1]), list.pairs.begin() + list.pair_ends[s]);
    for (const ChangeList& list : changes_)
      if (s < list.wall_ends.size())
        out.insert(out.end(), list.walls.begin() + (s == 0 ? 0 : list.wall_ends[s - 1]), list.walls.begin() + list.wall_ends[s]);
    return;
  }
  if (step != step_)
    throw std::out_of_range("contact changes of step " + std::to_string(step) + ": without listed changes "
                            "(list_contact_changes) only the last step's are known");
  const std::uint8_t* touch = contacts_.touching.data();
  const std::uint8_t* wall = wall_touching_.data();
  auto add_pair = [&](long q) { out.push_back({contacts_.first[q], contacts_.second[q], (touch[q] & 1u) != 0}); };
  auto add_walls = [&](long body) {
    const auto i = static_cast<std::uint32_t>(body);
    if (wall[i] & 4u) out.push_back({i, kBottomWall, (wall[i] & 1u) != 0});
    if (wall[i] & 8u) out.push_back({i, kTopWall, (wall[i] & 2u) != 0});
  };
  for_each_flagged(touch, 0, static_cast<long>(contacts_.size()), kPairChanged, add_pair);
  if (model_.has_walls()) for_each_flagged(wall, 0, static_cast<long>(wall_touching_.size()), kWallChanged, add_walls);
}

void Simulation::current_contacts(std::vector<ContactChange>& out) const {
  out.clear();
  for (std::size_t k = 0; k < contacts_.size(); ++k)
    if (contacts_.touching[k] & 1u) out.push_back({contacts_.first[k], contacts_.second[k], true});
  if (!model_.has_walls()) return;
  for (std::uint32_t i = 0; i < wall_touching_.size(); ++i) {
    if (wall_touching_[i] & 1u) out.push_back({i, kBottomWall, true});
    if (wall_touching_[i] & 2u) out.push_back({i, kTopWall, true});
  }
}

void Simulation::force_chain(std::vector<ChainContact>& out) const {
  out.clear();
  const bool friction = model_.frictional_grains();
  for (std::size_t k = 0; k < contacts_.size(); ++k) {
    if (!(contacts_.touching[k] & 1u)) continue;
    const std::uint32_t i = contacts_.first[k], j = contacts_.second[k];
    double dx, dy;
    separation(i, j, dx, dy);
    const double r = std::sqrt(dx * dx + dy * dy);
    const double nx = r > 0.0 ? dx / r : 1.0, ny = r > 0.0 ? dy / r : 0.0;
    const double ft = friction ? pair_ft_[k] : 0.0;
    // f = fn n + ft t with t = (-ny, nx), so fn = f . n exactly up to rounding.
    out.push_back({i, j, pair_fxy_[2 * k] * nx + pair_fxy_[2 * k + 1] * ny, ft});
  }
}

void Simulation::wall_contacts(std::vector<WallContact>& out) const {
  out.clear();
  // Without the pair buffers the whole body force would pass for the wall's.
  if (!pair_forces_known_) throw std::logic_error("wall_contacts: a restored engine has no force evaluation until it steps");
  if (!model_.has_walls()) return;
  const std::uint32_t* offsets = contacts_.offsets.data();
  const std::uint32_t* incident = contacts_.incident.data();
  // With the pair ring on, the incidence holds slots, not pairs: each slot read back as its
  // pair, and the same sum (x and y lane by lane as in sum_pair_forces).
  auto ring_sum = [&](std::uint32_t i) {
    PairSum sum;
    for (std::uint32_t e = offsets[i]; e < offsets[i + 1]; ++e) {
      const long k = ring_pair_of(i, incident[e] >> 1);
      const double sign = kPairSign[incident[e] & 1u];
      sum.fx += sign * pair_fxy_[2 * static_cast<std::size_t>(k)];
      sum.fy += sign * pair_fxy_[2 * static_cast<std::size_t>(k) + 1];
    }
    return sum;
  };
  for (std::uint32_t i = 0; i < wall_touching_.size(); ++i) {
    const std::uint8_t touching = wall_touching_[i] & 3u;
    if (touching == 0) continue;
    const PairSum pairs = ring_.on ? ring_sum(i) : sum_pair_forces<false>(offsets, incident, pair_fxy_.data(), nullptr, i);
    const double fx = pairs.fx, fy = pairs.fy;  // the gather's pair sum
    double ex = 0.0, ey = 0.0;
    for (const ExternalForce& f : external_)
      if (f.body == i) {
        ex += f.fx;
        ey += f.fy;
      }
    const double wx = (bodies_.fx[i] - ex) - fx, wy = (bodies_.fy[i] - ey) - fy;
    // A grain is far smaller than the gap, so it touches at most one wall at a time.
    if (touching & 1u) out.push_back({i, kBottomWall, wy, -wx});  // n = +e_y, t = -e_x
    if (touching & 2u) out.push_back({i, kTopWall, -wy, wx});     // n = -e_y, t = +e_x
  }
}

// ---- Observables: reductions in a fixed order (bodies, or the blocks of 64 the step sums),
// so they never depend on threads.

ForceBalance Simulation::force_balance() const {
  require_complete("force_balance");  // the plate's force comes from the second half-kick
  return summed_force_balance();
}

ForceBalance Simulation::summed_force_balance() const {
  ForceBalance f;
  f.tracer_contact_x = tracer_contact_x_;
  f.tracer_contact_y = tracer_contact_y_;
  for (double w : block_wall_fx_) f.wall_x += w;
  for (double p : block_plate_fx_) f.plate_x += p;
  return f;
}

void Simulation::grain_mean_velocity(double& vx, double& vy) const {
  require_complete("grain_mean_velocity");
  summed_grain_velocity(vx, vy);
}

StepSample Simulation::sample() const {
  require_complete("sample");
  StepSample out = tracer_part();
  finish_sample(out, step_);
  return out;
}

StepSample Simulation::tracer_part() const {
  StepSample out;
  if (has_tracer_) {
    const Bodies& b = bodies_;
    out.x = b.x[0] + model_.box_x * b.image_x[0];
    out.y = b.y[0];
    out.vx = b.vx[0];
    out.vy = b.vy[0];
    out.omega = b.omega[0];
  } else {
    out.x = out.y = out.vx = out.vy = out.omega = std::numeric_limits<double>::quiet_NaN();
  }
  return out;
}

void Simulation::finish_sample(StepSample& out, long step) const {
  out.step = step;
  out.time = step * model_.dt;  // as time()
  out.forces = summed_force_balance();
  summed_grain_velocity(out.grains_vx, out.grains_vy);
}

// The tracer's part was kept inside the pass, between the step's kicks (force_pass).
void Simulation::record_sample(long step) {
  StepSample out = tracer_at_sample_;
  finish_sample(out, step);
  samples_.push_back(out);
}

void Simulation::summed_grain_velocity(double& vx, double& vy) const {
  double px = 0.0, py = 0.0;
  for (double p : block_px_) px += p;
  for (double p : block_py_) py += p;
  vx = grain_mass_ > 0.0 ? px / grain_mass_ : 0.0;
  vy = grain_mass_ > 0.0 ? py / grain_mass_ : 0.0;
}

double Simulation::kinetic_energy() const {
  require_complete("kinetic_energy");
  double e = 0.0;
  const Bodies& b = bodies_;
  for (std::size_t i = 0; i < b.size(); ++i)
    e += 0.5 * b.mass[i] * (b.vx[i] * b.vx[i] + b.vy[i] * b.vy[i]) +
         0.5 * b.inertia[i] * b.omega[i] * b.omega[i];
  return e;
}

double Simulation::elastic_energy() const {
  const Bodies& b = bodies_;
  double e = 0.0;
  for (std::size_t k = 0; k < contacts_.size(); ++k) {
    const std::uint32_t i = contacts_.first[k], j = contacts_.second[k];
    double dx, dy;
    separation(i, j, dx, dy);
    const double overlap = b.radius[i] + b.radius[j] - std::sqrt(dx * dx + dy * dy);
    if (overlap > 0.0) {
      e += 0.5 * model_.normal_stiffness * overlap * overlap;
      const double xi = contacts_.tangential_spring[k];
      e += 0.5 * model_.tangential_stiffness * xi * xi;
    }
  }
  if (model_.has_walls()) {
    for (std::size_t i = 0; i < b.size(); ++i) {
      const double low = b.radius[i] - b.y[i], high = b.y[i] + b.radius[i] - model_.box_y;
      if (low > 0.0) e += 0.5 * model_.normal_stiffness * low * low;
      if (high > 0.0) e += 0.5 * model_.normal_stiffness * high * high;
      e += 0.5 * model_.tangential_stiffness *
           (wall_spring_bottom_[i] * wall_spring_bottom_[i] + wall_spring_top_[i] * wall_spring_top_[i]);
    }
  }
  return e;
}

double Simulation::largest_overlap(std::uint32_t* body) const {
  const Bodies& b = bodies_;
  double worst = 0.0;
  std::uint32_t where = 0;
  for (std::size_t k = 0; k < contacts_.size(); ++k) {
    const std::uint32_t i = contacts_.first[k], j = contacts_.second[k];
    double dx, dy;
    separation(i, j, dx, dy);
    const double overlap = b.radius[i] + b.radius[j] - std::sqrt(dx * dx + dy * dy);
    if (overlap > worst) {
      worst = overlap;
      where = j;
    }
  }
  if (model_.has_walls())
    for (std::uint32_t i = 0; i < b.size(); ++i) {
      const double overlap = wall_overlap(i);
      if (overlap > worst) {
        worst = overlap;
        where = i;
      }
    }
  if (body) *body = where;
  return worst;
}

long Simulation::touching_pairs() const {
  long count = 0;
  for (std::uint8_t t : contacts_.touching) count += t & 1u;
  return count;
}

namespace {
template <class... V>
std::size_t capacity_bytes(const V&... v) {
  return ((v.capacity() * sizeof(typename V::value_type)) + ...);
}
}  // namespace

std::size_t Simulation::memory_bytes() const {
  const Bodies& b = bodies_;
  const ContactList& c = contacts_;
  return capacity_bytes(b.x, b.y, b.image_x, b.image_y, b.vx, b.vy, b.omega, b.fx, b.fy, b.torque, b.radius, b.mass,
                        b.inv_mass, b.inertia) +
         capacity_bytes(c.first, c.second, c.tangential_spring, c.touching, c.offsets, c.incident, c.reference_x(),
                        c.reference_y(), c.reference_image_x(), c.reference_image_y()) +
         capacity_bytes(pair_fxy_, pair_ft_, wall_spring_bottom_, wall_spring_top_, block_wall_fx_, block_plate_fx_,
                        block_px_, block_py_,
                        wall_touching_, kick_class_, kick_factors_, block_first_pair_) +
         capacity_bytes(ring_.fxy, ring_.ft) + headstart_bytes() + sample_scratch_bytes();
}

std::size_t Simulation::headstart_bytes() const {
  std::size_t bytes = 0;
  for (const Headstart& h : headstarts_) bytes += capacity_bytes(h.spring, h.fxy, h.ft, h.touching);
  return bytes;
}

}  // namespace dragsim
