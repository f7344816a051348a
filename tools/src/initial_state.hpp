// Grain positions and diameters from outside: a LAMMPS data file (atom_style sphere) or a
// CSV with columns x, y, diameter. Malformed input is refused with the file and line.
#pragma once
#include <string>
#include <vector>

#include "checkpoint/errors.hpp"

namespace dragsim {

struct GrainSet {
  std::vector<double> x, y, diameter;
  bool has_box = false;        // LAMMPS data files carry their box
  double box_x = 0, box_y = 0;  // box lengths (origin shifted to 0)
};

// Reads either format, told apart by content (a LAMMPS data file has an "Atoms" section).
GrainSet read_initial_state(const std::string& path);

// Removes grains that overlap a disk (the tracer) at (cx, cy) of the given diameter, with
// periodic x (and y when periodic_y); returns how many were removed.
int remove_overlapping(GrainSet& grains, double cx, double cy, double diameter, double box_x,
                       double box_y, bool periodic_y);

}  // namespace dragsim
