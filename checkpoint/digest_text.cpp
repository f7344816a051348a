#include "checkpoint/digest_text.hpp"

#include <xxhash.h>

namespace dragsim {

std::string text_digest(const std::string& text) { return hex_digest(XXH64(text.data(), text.size(), 0)); }

}  // namespace dragsim
