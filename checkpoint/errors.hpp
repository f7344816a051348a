// The two kinds of failure a command ends with, by exit code (README "Running a scene"):
// bad input or usage exits 2, a failure while running exits 1. Every layer that reads
// what a user gave throws the first; every writer throws the second.
#pragma once
#include <stdexcept>

namespace dragsim {

// Bad input (exit code 2): an unreadable or malformed file, an impossible value.
struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// A failure while running (exit code 1): a blow-up, a full disk, an interrupt.
struct RunFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace dragsim
