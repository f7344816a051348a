// Pairing and statistics of contact lifetimes (contact_lifetimes.hpp), from the stream alone.
#include "replay/contact_lifetimes.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace dragsim {

const char* pair_type_name(PairType type) {
  switch (type) {
    case PairType::grain_grain: return "grain-grain";
    case PairType::grain_tracer: return "grain-tracer";
    case PairType::grain_wall: return "grain-wall";
    case PairType::tracer_wall: return "tracer-wall";
  }
  return "?";
}

const char* censoring_name(Censoring censoring) {
  switch (censoring) {
    case Censoring::none: return "none";
    case Censoring::left: return "left";
    case Censoring::right: return "right";
    case Censoring::both: return "both";
  }
  return "?";
}

PairType pair_type_of(std::uint32_t first, std::uint32_t second, bool has_tracer) {
  const bool tracer = has_tracer && first == 0;  // the tracer is body 0, so always `first`
  if (second == kBottomWallId || second == kTopWallId) return tracer ? PairType::tracer_wall : PairType::grain_wall;
  return tracer ? PairType::grain_tracer : PairType::grain_grain;
}

void ContactPairing::add(const Event& event) {
  if (auto* b = std::get_if<ContactBegin>(&event)) return add_change(b->step, b->first, b->second, true);
  if (auto* e = std::get_if<ContactEnd>(&event)) return add_change(e->step, e->first, e->second, false);
  const long step = std::visit([](const auto& ev) { return static_cast<long>(ev.step); }, event);
  if (first_step_ == kOpenEnd) first_step_ = step;
  last_step_ = std::max(last_step_, step);
}

void ContactPairing::add_change(long step, std::uint32_t first, std::uint32_t second, bool begin) {
  if (first_step_ == kOpenEnd) first_step_ = step;
  last_step_ = std::max(last_step_, step);
  ++(begin ? begins_ : ends_);
  if (step > to_) return;  // the window's table is the stream cut at `to`
  if (step >= from_) changes_.push_back({step, first, second, begin});
  const std::uint64_t key = static_cast<std::uint64_t>(first) << 32 | second;
  const auto it = open_.find(key);
  if (begin) {
    if (it != open_.end()) {
      ++repeated_begins_;  // the pair is open already: the lifetime runs from its first begin
      return;
    }
    // Begins at the stream's first step are its opening contacts (every contact of the start
    // state): they began then or before.
    open_.emplace(key, Open{step, order_++, step == first_step_});
    return;
  }
  if (it == open_.end()) {
    ++unmatched_ends_;  // no begin in the stream: it began before it, when is unknown
    emit(first, second, Open{kOpenEnd, order_++, true}, step);
    return;
  }
  emit(first, second, it->second, step);
  open_.erase(it);
}

void ContactPairing::emit(std::uint32_t first, std::uint32_t second, const Open& open, long end) {
  if (end < from_) return;  // over before the window
  ContactLifetime row;
  row.first = first;
  row.second = second;
  row.begin = open.begin;
  row.end = end;
  row.type = pair_type_of(first, second, has_tracer_);
  row.censored = open.left ? Censoring::left : Censoring::none;
  row.lifetime_steps = end - (open.begin == kOpenEnd ? first_step_ : open.begin);
  rows_.emplace_back(open.order, row);
}

std::vector<ContactLifetime> ContactPairing::finish(long last_step) {
  const long last = std::min(to_, last_step);
  for (const auto& [key, open] : open_) {
    ContactLifetime row;
    row.first = static_cast<std::uint32_t>(key >> 32);
    row.second = static_cast<std::uint32_t>(key & 0xFFFFFFFFu);
    row.begin = open.begin;
    row.end = kOpenEnd;
    row.type = pair_type_of(row.first, row.second, has_tracer_);
    row.censored = open.left ? Censoring::both : Censoring::right;
    row.lifetime_steps = last + 1 - open.begin;  // it touched at every step from begin to last
    rows_.emplace_back(open.order, row);
  }
  open_.clear();
  std::sort(rows_.begin(), rows_.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<ContactLifetime> rows;
  rows.reserve(rows_.size());
  for (auto& r : rows_) rows.push_back(r.second);
  rows_.clear();
  return rows;
}

LifetimeDistribution lifetime_distribution(const std::vector<const ContactLifetime*>& rows) {
  LifetimeDistribution d;
  std::vector<long> complete;
  for (const ContactLifetime* r : rows) {
    ++d.rows;
    switch (r->censored) {
      case Censoring::none: complete.push_back(r->lifetime_steps); break;
      case Censoring::left: ++d.left; break;
      case Censoring::right: ++d.right; break;
      case Censoring::both: ++d.both; break;
    }
  }
  d.complete = static_cast<long>(complete.size());
  d.edges.push_back(1.0);
  if (complete.empty()) {
    d.mean = d.median = d.q1 = d.q3 = NAN;
    return d;
  }
  std::sort(complete.begin(), complete.end());
  double sum = 0.0;
  for (long v : complete) sum += static_cast<double>(v);
  d.mean = sum / static_cast<double>(complete.size());
  // Linear interpolation between order statistics (numpy's default, Hyndman-Fan type 7).
  auto quantile = [&](double p) {
    const double h = p * static_cast<double>(complete.size() - 1);
    const auto lo = static_cast<std::size_t>(std::floor(h));
    const std::size_t hi = std::min(lo + 1, complete.size() - 1);
    return static_cast<double>(complete[lo]) + (h - static_cast<double>(lo)) * static_cast<double>(complete[hi] - complete[lo]);
  };
  d.q1 = quantile(0.25);
  d.median = quantile(0.5);
  d.q3 = quantile(0.75);
  d.min = complete.front();
  d.max = complete.back();
  // Edges 10^(k/5) steps from 1 until one lies above the longest lifetime.
  for (int k = 1; d.edges.back() <= static_cast<double>(d.max); ++k) d.edges.push_back(std::pow(10.0, k / 5.0));
  d.counts.assign(d.edges.size() - 1, 0);
  for (long v : complete) {
    const auto at = std::upper_bound(d.edges.begin(), d.edges.end(), static_cast<double>(v));
    if (at == d.edges.begin()) {
      ++d.under;  // shorter than one step: no stream of the engine has these
      continue;
    }
    ++d.counts[static_cast<std::size_t>(at - d.edges.begin()) - 1];
  }
  return d;
}

}  // namespace dragsim
