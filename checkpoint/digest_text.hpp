// Digests as the 16 hex digits that files and messages show.
#pragma once
#include <cstdint>
#include <cstdio>
#include <string>

namespace dragsim {

inline std::string hex_digest(std::uint64_t v) {
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(v));
  return text;
}

// XXH64 (seed 0) of a text's bytes, as hex: the scenario's hash in provenance records, which
// anyone recomputes with python3-xxhash from the resolved scenario.toml.
std::string text_digest(const std::string& text);

}  // namespace dragsim
