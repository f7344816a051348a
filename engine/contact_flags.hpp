// The contact-change flags of the pair list (contact_list.hpp's `touching`) and of the walls
// (Simulation's wall_touching_), and a scan over them that tests eight at a time.
#pragma once
#include <algorithm>
#include <cstdint>
#include <cstring>

namespace dragsim {
// Internal linkage, as when these lived in simulation.cpp: each file that includes this has
// its own copy, so one built for another instruction set is never linked into scalar code.
namespace {

// Bit 1 of a pair's flag, bits 2-3 of a body's wall flag ("it changed"), in eight bytes.
constexpr std::uint64_t kPairChanged = 0x0202020202020202ULL, kWallChanged = 0x0c0c0c0c0c0c0c0cULL;
inline bool any_flag_set(const std::uint8_t* p, std::uint64_t mask) {
  std::uint64_t word;
  std::memcpy(&word, p, sizeof word);
  return (word & mask) != 0;
}
// Calls visit(q) for each q in [begin, end) whose flag has a bit of `mask` set. Changes are
// rare: eight flags are tested at a time, and looked at closer only where one is set.
template <class Visit>
void for_each_flagged(const std::uint8_t* flags, long begin, long end, std::uint64_t mask, Visit visit) {
  const auto bits = static_cast<std::uint8_t>(mask & 0xffu);
  for (long k = begin; k < end; k += 8) {
    if (k + 8 <= end && !any_flag_set(flags + k, mask)) continue;
    for (long q = k; q < std::min(k + 8, end); ++q)
      if (flags[q] & bits) visit(q);
  }
}

}  // namespace
}  // namespace dragsim
