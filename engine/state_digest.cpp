// Simulation::state_digest() (engine/simulation.hpp), in a file of its own: no step reads
// it, only observers (checkpoints, the audit, the tests), and its byte layout is a promise
// of its own (README.md, "Checking a digest by hand").
#include "engine/simulation.hpp"

#include <bit>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include <xxhash.h>

namespace dragsim {

// Digest: XXH64 (seed 0, libxxhash) over the state's bytes in a documented order
// (README.md, "Checking a digest by hand"; tests/digest_from_hdf5.py recomputes it from a
// checkpoint): every value as its little-endian bytes, in particle-id order.

namespace {
class Hasher {
 public:
  Hasher() : state_(XXH64_createState()) {
    if (state_ == nullptr || XXH64_reset(state_, 0) != XXH_OK) {
      XXH64_freeState(state_);
      throw std::runtime_error("state_digest: cannot set up an XXH64 state");
    }
  }
  ~Hasher() { XXH64_freeState(state_); }
  Hasher(const Hasher&) = delete;
  Hasher& operator=(const Hasher&) = delete;

  void add_i64(std::int64_t v) { put(static_cast<std::uint64_t>(v), 8); }
  void add_i32(std::int32_t v) { put(static_cast<std::uint32_t>(v), 4); }
  void add_u32(std::uint32_t v) { put(v, 4); }
  void add_f64(double v) { put(std::bit_cast<std::uint64_t>(v), 8); }
  // A whole array of binary64: on a little-endian machine its memory is the layout's bytes.
  template <class Allocator>
  void add(const std::vector<double, Allocator>& values) {
    if constexpr (std::endian::native == std::endian::little) {
      flush();
      if (!values.empty()) XXH64_update(state_, values.data(), values.size() * sizeof(double));
    } else {
      for (double v : values) add_f64(v);
    }
  }
  std::uint64_t value() {
    flush();
    return XXH64_digest(state_);
  }

 private:
  // Small values go through a fixed buffer, so that XXH64_update sees long runs.
  void put(std::uint64_t v, int bytes) {
    if (fill_ + static_cast<std::size_t>(bytes) > sizeof buffer_) flush();
    for (int k = 0; k < bytes; ++k) buffer_[fill_++] = static_cast<unsigned char>(v >> (8 * k));
  }
  void flush() {
    if (fill_ > 0) XXH64_update(state_, buffer_, fill_);
    fill_ = 0;
  }

  XXH64_state_t* state_;
  unsigned char buffer_[4096];
  std::size_t fill_ = 0;
};
}  // namespace

// The layout, field by field (README.md lists the same): step i64; body count n i64;
// x[n], y[n] f64; (image_x, image_y) i32 pairs, body by body; vx, vy, omega, fx, fy, torque
// f64[n]; wall springs bottom, top f64[n]; then, for every tangential spring whose bits are
// not all zero (so -0.0 counts), by (first, second) pair in canonical order: first u32,
// second u32, xi f64. Only non-zero springs, so the digest does not depend on which
// non-touching pairs the Verlet list happens to hold; these are exactly /springs/ of a
// checkpoint.
std::uint64_t Simulation::state_digest() const {
  require_complete("state_digest");
  Hasher h;
  const Bodies& b = bodies_;
  h.add_i64(step_);
  h.add_i64(static_cast<std::int64_t>(b.size()));
  h.add(b.x);
  h.add(b.y);
  for (std::size_t i = 0; i < b.size(); ++i) {
    h.add_i32(b.image_x[i]);
    h.add_i32(b.image_y[i]);
  }
  h.add(b.vx);
  h.add(b.vy);
  h.add(b.omega);
  h.add(b.fx);
  h.add(b.fy);
  h.add(b.torque);
  h.add(wall_spring_bottom_);
  h.add(wall_spring_top_);
  for (std::size_t k = 0; k < contacts_.size(); ++k) {
    const double xi = contacts_.tangential_spring[k];
    if (std::bit_cast<std::uint64_t>(xi) == 0) continue;
    h.add_u32(contacts_.first[k]);
    h.add_u32(contacts_.second[k]);
    h.add_f64(xi);
  }
  return h.value();
}

}  // namespace dragsim
