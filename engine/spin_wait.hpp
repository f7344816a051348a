// The spin before a sleep, for the team's waits inside a step (TeamBarrier, PassFlag).
//
// A wait within a step of 15k grains is microseconds: spin for about 0.1 ms (a pause is
// 20-30 ns here), then sleep, so that a thread whose partner lost its CPU to another
// process does not hold its own CPU for long (libgomp spins for longer).
#pragma once

namespace dragsim {

// True as soon as done() is; false when about 0.1 ms of pauses went by without it.
template <class Done>
bool spin_until(Done done) {
  constexpr int kSpins = 4000;
  for (int spin = 0; spin < kSpins; ++spin) {
    if (done()) return true;
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();  // lets the core's other work (and its sibling) go on
#endif
  }
  return false;
}

}  // namespace dragsim
