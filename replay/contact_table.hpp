// The contact-event table (`dragsim events`): every contact lifetime of a run's event
// stream (contact_lifetimes.hpp), where it began relative to the tracer (one replay pass),
// the raw changes, and the lifetime distributions per pair type and in front of the tracer
// (contacts.json).
#pragma once
#include <string>

#include "replay/contact_lifetimes.hpp"

namespace dragsim {

struct EventsOptions {
  std::string dir, out;
  long from = -1, to = -1;  // -1: the stream's first / last step
  bool positions = true;
  double front_gap = 1.5;   // "in front": contact point within this distance of the tracer surface (d)
  int threads = 1;
};

// `dragsim events DIR --out FILE.h5|FILE.csv`. Returns the exit code.
int events_command(const EventsOptions& options);

}  // namespace dragsim
