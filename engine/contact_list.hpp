// Candidate contact pairs: a cell list plus a Verlet list with a skin, and the tangential
// spring of every pair. Pairs are kept in canonical order (first < second, sorted), and
// each body's incident pairs are listed by ascending partner id, so force sums never
// depend on when the list was rebuilt or on the thread count. The tracer (body 0, when
// present) does not set the cell size: it queries the cells its disk covers.
#pragma once
#include <cstdint>
#include <span>
#include <vector>

#include "engine/bodies.hpp"
#include "engine/model.hpp"

namespace dragsim {

class ContactList {
 public:
  // Pairs, sorted by (first, second) with first < second.
  PageArray<std::uint32_t> first, second;
  PageArray<double> tangential_spring;  // xi along t = e_z x n; 0 while not touching
  // Bit 0: touching at the last force evaluation; bit 1: that changed in it (for events).
  PageArray<std::uint8_t> touching;

  // Incidence: for body b, entries offsets[b] .. offsets[b+1] of `incident` hold
  // (pair index << 1) | (b is the pair's second body), by ascending partner id. (The
  // engine may renumber the entries' pair indices as slots of its force buffers:
  // Simulation's pair ring.)
  PageArray<std::uint32_t> offsets;
  PageArray<std::uint32_t> incident;
  // (Re)builds offsets and incident, for n bodies, from the pairs; `aside`: so that a throw
  // leaves them as they were (both at once for a while).
  void build_incidence(std::size_t n, bool aside = false);

  // Rebuild from scratch with this skin, carrying each surviving pair's tangential spring over.
  void rebuild(const Bodies& bodies, const Model& model, bool has_tracer, double skin);
  // The same rebuild in three parts, for a team: begin_rebuild (one thread: the cells),
  // then search (any threads at once, each for its own range of first bodies, into its own
  // part), then end_rebuild (one thread, after every search) with parts that cover
  // [0, bodies) in ascending order. The list is the same as rebuild's, however it is split.
  // Until end_rebuild, the list is the old one: a search that threw leaves it so.
  struct alignas(64) SearchPart {  // a line of its own: each thread grows its part's vectors
    PageArray<std::uint32_t> first, second, row;
  };
  void begin_rebuild(const Bodies& bodies, const Model& model, bool has_tracer, double skin);
  void search(const Bodies& bodies, const Model& model, std::uint32_t begin, std::uint32_t end, SearchPart& out) const;
  // The room search() will want in `out` for first bodies [begin, end), from the old list
  // (search makes it if it is not there): a thread may make its parts' room for the others.
  void reserve_search(SearchPart& out, std::uint32_t begin, std::uint32_t end) const;
  void end_rebuild(const Bodies& bodies, std::span<SearchPart* const> parts);
  // The skin of the last build; the tracer's is wider (tracer_skin()).
  double skin() const { return skin_; }
  // The tracer moves fastest; a wider skin of its own keeps it from forcing most rebuilds.
  static double tracer_skin(double skin) { return skin > 1.0 ? skin : 1.0; }
  double tracer_skin() const { return tracer_skin(skin_); }
  // The widest skin whose cells (2 largest grain radii + skin) still fit 3 times into each
  // periodic axis, with a 0.1% margin; from the grains of the last build.
  double widest_skin(const Model& model) const;
  // Positions at the last rebuild: a rebuild is due once a body has moved half the skin.
  const PageArray<double>& reference_x() const { return x_at_build_; }
  const PageArray<double>& reference_y() const { return y_at_build_; }
  const PageArray<std::int32_t>& reference_image_x() const { return image_x_at_build_; }
  const PageArray<std::int32_t>& reference_image_y() const { return image_y_at_build_; }

  std::size_t size() const { return first.size(); }
  long rebuild_count() const { return rebuilds_; }

 private:
  PageArray<double> x_at_build_, y_at_build_;
  PageArray<std::int32_t> image_x_at_build_, image_y_at_build_;
  struct CellGrid {
    int nx = 1, ny = 1;
    double inv_size_x = 0.0, inv_size_y = 0.0;
    // Cells are numbered along the axis the bodies' ids run along (packing.hpp's
    // memory_order), so that bodies in id order find their cells close in memory.
    bool y_fastest = false;
    int cell_x(double x) const;
    int cell_y(double y) const;
    int index(int cx, int cy) const { return y_fastest ? cx * ny + cy : cy * nx + cx; }
  };
  struct Building {  // what begin_rebuild chose, for the search and end_rebuild
    bool has_tracer = false;
    double skin = 0.0, max_grain_radius = 0.0;
  };
  CellGrid grid_;
  std::size_t n_at_build_ = 0;  // bodies at the last build
  Building building_;
  // Scratch of a rebuild (released at its end).
  PageArray<std::uint32_t> cell_start_, cell_bodies_, row_;
  PageArray<std::uint32_t> new_first_, new_second_;
  PageArray<double> new_spring_;
  PageArray<std::uint8_t> new_touching_;
  long rebuilds_ = 0;
  double skin_ = 0.0;
  double max_grain_radius_ = 0.0;
};

// Minimum-image separation along a periodic axis of length box.
inline double minimum_image(double d, double box) {
  const double half = 0.5 * box;
  if (d > half) return d - box;
  if (d < -half) return d + box;
  return d;
}

}  // namespace dragsim
