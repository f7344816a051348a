// Contact lifetimes from the event stream alone: each begin paired with the next end of the
// same pair, with its pair type and censoring, and the lifetime statistics of a class of
// them. `dragsim events` (contact_table.hpp) adds where each began and writes the files.
#pragma once
#include <cstdint>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "replay/event_stream.hpp"

namespace dragsim {

enum class PairType : std::uint8_t { grain_grain, grain_tracer, grain_wall, tracer_wall };
// left: open at the stream's first step (it began there or before: its begin is a bound);
// right: still open at the window's (or the stream's) last step.
enum class Censoring : std::uint8_t { none, left, right, both };
const char* pair_type_name(PairType type);
const char* censoring_name(Censoring censoring);

constexpr long kOpenEnd = -1;

struct ContactLifetime {
  std::uint32_t first = 0, second = 0;  // canonical (first < second), or (body, wall id)
  long begin = 0;                        // the step its begin event carries (-1: no begin in the stream)
  long end = kOpenEnd;                   // the step of its end event; kOpenEnd: still open
  PairType type = PairType::grain_grain;
  Censoring censored = Censoring::none;
  // Steps the pair touched: end - begin; for a right-censored one last + 1 - begin (last:
  // the window's last step), a lower bound like every censored one.
  long lifetime_steps = 0;
  // The contact point at the begin step, from the tracer centre (minimum image): dx, dy; its
  // distance from the tracer's surface; its angle from the drive direction (-x), counter-
  // clockwise, in (-180, 180]. NaN without positions.
  double dx = 0.0, dy = 0.0, surface_gap = 0.0, angle_deg = 0.0;
};

struct ContactChangeRow {
  long step = 0;
  std::uint32_t first = 0, second = 0;
  bool begin = false;
};

// Pairs a stream's contact changes, fed in stream order, into the lifetimes that overlap the
// window [from, to]: begin <= to and (end >= from, or open). Everything after `to` is only
// counted, so a window's table is the table of the stream cut at `to`.
class ContactPairing {
 public:
  ContactPairing(long from, long to, bool has_tracer) : from_(from), to_(to), has_tracer_(has_tracer) {}
  // Every event of the stream, in order (the first one's step is the stream's first step).
  void add(const Event& event);
  void add_change(long step, std::uint32_t first, std::uint32_t second, bool begin);
  // The rows by the order of their begins in the stream; `last_step` is the last step the
  // stream (valid prefix) holds.
  std::vector<ContactLifetime> finish(long last_step);

  const std::vector<ContactChangeRow>& changes() const { return changes_; }  // inside the window
  long first_step() const { return first_step_; }
  long last_seen_step() const { return last_step_; }
  long begins() const { return begins_; }  // the whole stream's
  long ends() const { return ends_; }
  long unmatched_ends() const { return unmatched_ends_; }    // an end with no open begin
  long repeated_begins() const { return repeated_begins_; }  // a begin of an open pair

 private:
  struct Open {
    long begin, order;
    bool left;
  };
  void emit(std::uint32_t first, std::uint32_t second, const Open& open, long end);
  long from_, to_;
  bool has_tracer_;
  long first_step_ = kOpenEnd, last_step_ = kOpenEnd, order_ = 0;
  long begins_ = 0, ends_ = 0, unmatched_ends_ = 0, repeated_begins_ = 0;
  std::vector<ContactChangeRow> changes_;
  std::vector<std::pair<long, ContactLifetime>> rows_;  // (order of the begin, row)
  std::unordered_map<std::uint64_t, Open> open_;  // by first << 32 | second
};

PairType pair_type_of(std::uint32_t first, std::uint32_t second, bool has_tracer);

// The lifetime statistics of one class of rows (contacts.json): complete rows only in the
// quantiles and histogram (censored lifetimes are lower bounds).
struct LifetimeDistribution {
  long rows = 0, complete = 0, left = 0, right = 0, both = 0;
  double mean = 0.0, median = 0.0, q1 = 0.0, q3 = 0.0;  // steps; NaN without complete rows
  long min = 0, max = 0;
  std::vector<double> edges;  // log-spaced, 5 a decade from 1 step: edges[k] = 10^(k/5)
  std::vector<long> counts;   // counts[k]: lifetimes in [edges[k], edges[k+1])
  long under = 0;             // shorter than one step (no engine's stream has them)
};
LifetimeDistribution lifetime_distribution(const std::vector<const ContactLifetime*>& rows);

}  // namespace dragsim
