// A position's neighbour cell as an int, without converting NaN or a value past int's range
// to int, which is undefined behaviour: a body that blew up moves far at once, so it starts
// a list rebuild before the stability check (every 100 steps of a run) sees it.
#pragma once
#include <cmath>

namespace dragsim {

// The most cells a neighbour grid may have along one axis (ContactList::rebuild refuses more),
// so that floor_cell's clamp never cuts a cell a body in the box can reach.
constexpr int kMaxCellsPerAxis = 1 << 20;
// And in all: the cell list's counts (one int each) stay a few hundred MB at most.
constexpr double kMaxCells = 1 << 28;

// The cell of v (a position times cells per unit length) in [0, n): below 0 and NaN give 0,
// n - 1 and above give n - 1. For every v in between, the truncation of v: the same cell as
// floor(v) or as a clamp after the conversion, wherever that conversion was defined.
inline int clamped_cell(double v, int n) {
  if (!(v >= 0.0)) return 0;  // NaN too
  if (v >= n - 1) return n - 1;
  return static_cast<int>(v);
}

// floor(v) as an int, held within +-2 kMaxCellsPerAxis (NaN at the lower end): the tracer's
// reach, which may lie outside the box. The span of two such values stays well inside int.
inline int floor_cell(double v) {
  constexpr int kLimit = 2 * kMaxCellsPerAxis;
  const double f = std::floor(v);
  if (!(f >= -kLimit)) return -kLimit;  // NaN too
  if (f > kLimit) return kLimit;
  return static_cast<int>(f);
}

}  // namespace dragsim
