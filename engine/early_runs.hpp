// A team thread's early pairs are runs [first, second) of pair indices, in order
// (Simulation::EarlyPairs). Its other pairs are the gaps between them.
#pragma once
#include <algorithm>
#include <cstddef>
#include <utility>
#include <vector>

namespace dragsim {

using PairRuns = std::vector<std::pair<long, long>>;

// Calls visit(a, b) for each piece [a, b) of [from, to) outside the runs, in order. `run` is
// the index of the first run not below `from`, kept by the caller between calls that go up
// the list (start it at 0).
template <class Visit>
void for_each_gap(const PairRuns& runs, std::size_t& run, long from, long to, Visit visit) {
  while (from < to) {
    while (run < runs.size() && runs[run].second <= from) ++run;
    if (run < runs.size() && runs[run].first <= from) {
      from = runs[run].second;
      continue;
    }
    const long end = run < runs.size() ? std::min(to, runs[run].first) : to;
    visit(from, end);
    from = end;
  }
}

}  // namespace dragsim
