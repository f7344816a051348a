// Verlet-list construction. Rebuild timing is invisible in the results: only touching
// pairs produce force, springs travel with their (first, second) key, and each body's
// incident pairs are ordered by partner id. The search for pairs may be split among a
// team's threads by ranges of first bodies (their parts, joined in order, are the serial
// list); the rest is serial. Its scratch is given back after each rebuild (rebuilds are
// rare, so holding it would cost memory for nothing).
#include "engine/contact_list.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "engine/cell_index.hpp"
#include "engine/packing.hpp"

namespace dragsim {

int ContactList::CellGrid::cell_x(double x) const { return clamped_cell(x * inv_size_x, nx); }
int ContactList::CellGrid::cell_y(double y) const { return clamped_cell(y * inv_size_y, ny); }

void ContactList::rebuild(const Bodies& bodies, const Model& model, bool has_tracer, double skin) {
  begin_rebuild(bodies, model, has_tracer, skin);
  SearchPart part;
  search(bodies, model, 0, static_cast<std::uint32_t>(bodies.size()), part);
  SearchPart* parts[] = {&part};
  end_rebuild(bodies, parts);
}

void ContactList::begin_rebuild(const Bodies& bodies, const Model& model, bool has_tracer, double skin) {
  if (!(skin > 0.0)) throw std::invalid_argument("the Verlet skin must be positive");
  const std::uint32_t n = static_cast<std::uint32_t>(bodies.size());
  const std::uint32_t first_grain = has_tracer ? 1 : 0;
  double max_grain_radius = 0.0;
  for (std::uint32_t b = first_grain; b < n; ++b)
    max_grain_radius = std::max(max_grain_radius, bodies.radius[b]);
  const double cell_size = 2.0 * max_grain_radius + skin;
  const bool periodic_y = model.y_boundary == YBoundary::periodic;

  CellGrid& grid = grid_;
  grid = CellGrid{};
  const double cells_x = std::floor(model.box_x / cell_size), cells_y = std::floor(model.box_y / cell_size);
  if (!(cells_x <= kMaxCellsPerAxis && cells_y <= kMaxCellsPerAxis && cells_x * cells_y <= kMaxCells))
    throw std::invalid_argument("box too large for the neighbour cells: " + std::to_string(cells_x) + " x " +
                                std::to_string(cells_y) + " cells of " + std::to_string(cell_size) +
                                " d; at most 2^20 per axis and 2^28 in all");
  grid.nx = std::max(1, static_cast<int>(cells_x));
  grid.ny = std::max(1, static_cast<int>(cells_y));
  if (grid.nx < 3 || (periodic_y && grid.ny < 3))
    throw std::invalid_argument("box too small for the neighbour cells: it must span at least "
                                "3 cells of " + std::to_string(cell_size) + " d per periodic axis");
  grid.inv_size_x = grid.nx / model.box_x;
  grid.inv_size_y = grid.ny / model.box_y;
  grid.y_fastest = ids_run_along_y(model.box_x, model.box_y, periodic_y);
  const int cell_count = grid.nx * grid.ny;

  // Counting sort of grains into cells, ascending id inside each cell.
  cell_start_.assign(cell_count + 1, 0);
  for (std::uint32_t b = first_grain; b < n; ++b)
    ++cell_start_[grid.index(grid.cell_x(bodies.x[b]), grid.cell_y(bodies.y[b])) + 1];
  for (int c = 0; c < cell_count; ++c) cell_start_[c + 1] += cell_start_[c];
  cell_bodies_.resize(n - first_grain);
  {
    auto& fill = row_;
    fill.assign(cell_start_.begin(), cell_start_.end() - 1);
    for (std::uint32_t b = first_grain; b < n; ++b)
      cell_bodies_[fill[grid.index(grid.cell_x(bodies.x[b]), grid.cell_y(bodies.y[b]))]++] = b;
  }

  building_ = {has_tracer, skin, max_grain_radius};
}

void ContactList::search(const Bodies& bodies, const Model& model, std::uint32_t begin, std::uint32_t end,
                         SearchPart& out) const {
  const CellGrid& grid = grid_;
  const bool has_tracer = building_.has_tracer, periodic_y = model.y_boundary == YBoundary::periodic;
  const double skin = building_.skin, max_grain_radius = building_.max_grain_radius;
  auto& partners = out.row;  // a's partners above it
  out.first.clear();
  out.second.clear();
  reserve_search(out, begin, end);
  auto within = [&](std::uint32_t a, std::uint32_t b, double reach) {
    const double dx = minimum_image(bodies.x[a] - bodies.x[b], model.box_x);
    const double dy_raw = bodies.y[a] - bodies.y[b];
    const double dy = periodic_y ? minimum_image(dy_raw, model.box_y) : dy_raw;
    return dx * dx + dy * dy < reach * reach;
  };
  // Visit the grains of the cells in [cx0, cx1] x [cy0, cy1], each cell once.
  auto visit_cells = [&](int cx0, int cx1, int cy0, int cy1, auto&& visit) {
    if (cx1 - cx0 + 1 >= grid.nx) { cx0 = 0; cx1 = grid.nx - 1; }
    if (periodic_y) {
      if (cy1 - cy0 + 1 >= grid.ny) { cy0 = 0; cy1 = grid.ny - 1; }
    } else {
      cy0 = std::max(cy0, 0);
      cy1 = std::min(cy1, grid.ny - 1);
    }
    for (int cy = cy0; cy <= cy1; ++cy) {
      const int wy = (cy % grid.ny + grid.ny) % grid.ny;
      for (int cx = cx0; cx <= cx1; ++cx) {
        const int cell = grid.index((cx % grid.nx + grid.nx) % grid.nx, wy);
        for (std::uint32_t k = cell_start_[cell]; k < cell_start_[cell + 1]; ++k)
          visit(cell_bodies_[k]);
      }
    }
  };

  for (std::uint32_t a = begin; a < end; ++a) {
    std::uint32_t count = 0;  // a's partners above it: partners[0, count)
    const bool is_tracer = has_tracer && a == 0;
    if (is_tracer) {
      partners.clear();
      const double reach_max = bodies.radius[0] + max_grain_radius + tracer_skin(skin);
      const int cx0 = floor_cell((bodies.x[0] - reach_max) * grid.inv_size_x);
      const int cx1 = floor_cell((bodies.x[0] + reach_max) * grid.inv_size_x);
      const int cy0 = floor_cell((bodies.y[0] - reach_max) * grid.inv_size_y);
      const int cy1 = floor_cell((bodies.y[0] + reach_max) * grid.inv_size_y);
      visit_cells(cx0, cx1, cy0, cy1, [&](std::uint32_t b) {
        if (within(0, b, bodies.radius[0] + bodies.radius[b] + tracer_skin(skin))) partners.push_back(b);
      });
      count = static_cast<std::uint32_t>(partners.size());
    } else {
      // The 3 x 3 cells around a's (fewer at a wall), each once: the same set as
      // visit_cells(cx - 1, cx + 1, cy - 1, cy + 1), without the integer divisions of its
      // wrapping, which took a third of a rebuild (3.1 ms at 15k grains). The grid has at
      // least 3 cells per periodic axis, so the wrapped neighbours are distinct. Three
      // cells along the numbering's fast axis are one run of cell_bodies_ unless they wrap.
      const int cx = grid.cell_x(bodies.x[a]);
      const int cy = grid.cell_y(bodies.y[a]);
      const bool y_fast = grid.y_fastest;
      const int slow = y_fast ? cx : cy, fast = y_fast ? cy : cx;
      const int slow_n = y_fast ? grid.nx : grid.ny, fast_n = y_fast ? grid.ny : grid.nx;
      const bool slow_periodic = y_fast || periodic_y, fast_periodic = !y_fast || periodic_y;
      std::uint32_t runs[9][2];
      int run_count = 0;
      std::uint32_t candidates = 0;
      for (int d = -1; d <= 1; ++d) {
        int line = slow + d;
        if (slow_periodic) line = line < 0 ? line + slow_n : (line >= slow_n ? line - slow_n : line);
        else if (line < 0 || line >= slow_n) continue;
        const int base = line * fast_n;
        auto add_run = [&](int c0, int c1) {  // the cells [c0, c1) of this line
          runs[run_count][0] = cell_start_[base + c0];
          runs[run_count][1] = cell_start_[base + c1];
          candidates += runs[run_count][1] - runs[run_count][0];
          ++run_count;
        };
        if (!fast_periodic) {
          add_run(std::max(fast - 1, 0), std::min(fast + 1, fast_n - 1) + 1);
        } else if (fast >= 1 && fast + 1 < fast_n) {
          add_run(fast - 1, fast + 2);
        } else {
          const int low = fast == 0 ? fast_n - 1 : fast - 1, high = fast + 1 == fast_n ? 0 : fast + 1;
          for (const int c : {low, fast, high}) add_run(c, c + 1);
        }
      }
      // Every candidate is tested and written, and only the kept ones are counted: about
      // half are below a and most are out of reach, and as branches these tests
      // mispredicted often (another fifth of a rebuild). The same tests as within() for
      // b > a, so the same pairs.
      if (partners.size() < candidates) partners.resize(candidates);
      std::uint32_t* kept = partners.data();
      const double xa = bodies.x[a], ya = bodies.y[a], ra = bodies.radius[a];
      for (int r = 0; r < run_count; ++r) {
        for (std::uint32_t k = runs[r][0]; k < runs[r][1]; ++k) {
          const std::uint32_t b = cell_bodies_[k];
          const double dx = minimum_image(xa - bodies.x[b], model.box_x);
          const double dy_raw = ya - bodies.y[b];
          const double dy = periodic_y ? minimum_image(dy_raw, model.box_y) : dy_raw;
          const double reach = ra + bodies.radius[b] + skin;
          kept[count] = b;
          count += static_cast<std::uint32_t>(b > a) & static_cast<std::uint32_t>(dx * dx + dy * dy < reach * reach);
        }
      }
    }
    std::sort(partners.begin(), partners.begin() + count);
    for (std::uint32_t k = 0; k < count; ++k) {
      out.first.push_back(a);
      out.second.push_back(partners[k]);
    }
  }
}

void ContactList::reserve_search(SearchPart& out, std::uint32_t begin, std::uint32_t end) const {
  // As many pairs per body as the old list had, and a tenth more: push_back's doublings
  // (each a new allocation, its pages faulted in) took a tenth of the search.
  if (n_at_build_ == 0 || end <= begin) return;
  const std::size_t room = first.size() * (end - begin) / n_at_build_ * 11 / 10 + 64;
  out.first.reserve(room);
  out.second.reserve(room);
}

void ContactList::end_rebuild(const Bodies& bodies, std::span<SearchPart* const> parts) {
  const std::uint32_t n = static_cast<std::uint32_t>(bodies.size());
  // The parts cover ascending ranges of first bodies: joined in order, they are sorted.
  std::size_t pairs = 0;
  for (const SearchPart* part : parts) pairs += part->first.size();
  new_first_.clear();
  new_second_.clear();
  new_first_.reserve(pairs);
  new_second_.reserve(pairs);
  for (SearchPart* part : parts) {
    new_first_.insert(new_first_.end(), part->first.begin(), part->first.end());
    new_second_.insert(new_second_.end(), part->second.begin(), part->second.end());
    *part = SearchPart{};  // given back before the merge's arrays are made
  }

  // Carry springs and touching flags over by merging the two sorted pair lists.
  new_spring_.assign(new_first_.size(), 0.0);
  new_touching_.assign(new_first_.size(), 0);
  for (std::size_t p = 0, q = 0; p < first.size() && q < new_first_.size();) {
    const auto old_key = (std::uint64_t{first[p]} << 32) | second[p];
    const auto new_key = (std::uint64_t{new_first_[q]} << 32) | new_second_[q];
    if (old_key < new_key) {
      ++p;
    } else if (new_key < old_key) {
      ++q;
    } else {
      new_touching_[q] = touching[p];
      new_spring_[q++] = tangential_spring[p++];
    }
  }
  first.swap(new_first_);
  second.swap(new_second_);
  tangential_spring.swap(new_spring_);
  touching.swap(new_touching_);
  // The old list is not needed until the next rebuild: give its memory back rather than
  // hold two lists (rebuilds are rare, so the allocation costs nothing measurable).
  decltype(new_first_)().swap(new_first_);
  decltype(new_second_)().swap(new_second_);
  decltype(new_spring_)().swap(new_spring_);
  decltype(new_touching_)().swap(new_touching_);

  build_incidence(n);

  // The cell list is not needed until the next rebuild either.
  decltype(cell_start_)().swap(cell_start_);
  decltype(cell_bodies_)().swap(cell_bodies_);

  n_at_build_ = n;
  x_at_build_ = bodies.x;
  y_at_build_ = bodies.y;
  image_x_at_build_ = bodies.image_x;
  image_y_at_build_ = bodies.image_y;
  ++rebuilds_;
  skin_ = building_.skin;
  max_grain_radius_ = building_.max_grain_radius;
}

// Incidence lists. Pairs are visited in (first, second) order, so body b receives its
// partners below b first (as second) and then those above b (as first): ascending.
// `aside`: built in new arrays and swapped in, so that a throw leaves the old lists (at the
// cost of both at once); otherwise in place, as a list build does.
void ContactList::build_incidence(std::size_t n, bool aside) {
  PageArray<std::uint32_t> new_offsets, new_incident;
  PageArray<std::uint32_t>& o = aside ? new_offsets : offsets;
  PageArray<std::uint32_t>& in = aside ? new_incident : incident;
  o.assign(n + 1, 0);
  for (std::size_t k = 0; k < first.size(); ++k) {
    ++o[first[k] + 1];
    ++o[second[k] + 1];
  }
  for (std::size_t b = 0; b < n; ++b) o[b + 1] += o[b];
  in.resize(2 * first.size());
  row_.assign(o.begin(), o.end() - 1);
  for (std::uint32_t k = 0; k < first.size(); ++k) {
    in[row_[first[k]]++] = k << 1;
    in[row_[second[k]]++] = (k << 1) | 1u;
  }
  decltype(row_)().swap(row_);  // scratch, not needed until the next build
  if (aside) {
    offsets.swap(new_offsets);
    incident.swap(new_incident);
  }
}

double ContactList::widest_skin(const Model& model) const {
  double span = model.box_x;
  if (model.y_boundary == YBoundary::periodic) span = std::min(span, model.box_y);
  return 0.999 * span / 3.0 - 2.0 * max_grain_radius_;
}

}  // namespace dragsim
