// Auditing a finished run: is every checkpoint interval and every logged digest reproduced?
#pragma once
#include <string>

namespace dragsim {

// Re-runs every checkpoint interval, comparing the digests of checkpoints and of the event
// stream along the way. 0: all match; 1: divergence (the first step is named); 2: files
// damaged or from a build that cannot replay them bitwise.
int audit_command(const std::string& dir, int threads);

}  // namespace dragsim
