// Coarse-grained fields in the tracer's frame (the paper's Fig. 2): density, area
// fraction, velocity, granular temperature, and kinetic and contact stress on a square grid
// around the tracer, averaged over the samples of a replayed window of one run or more.
#pragma once
#include <utility>
#include <string>
#include <vector>

#include "replay/observer.hpp"

namespace dragsim {

struct FieldOptions {
  long from = 0, to = 0;     // the window [from, to] of the run, in steps
  long every = 100;          // steps between samples
  double bin = 2.0;          // bin side, d (a few grains per bin)
  double half_width = 25.0;  // the grid covers [-half_width, half_width]^2 around the tracer
  int threads = 1;
};

// The averaged maps, [iy][ix] row-major, side x side bins; bins no grain visited have NaN
// velocity, temperature and kinetic pressure (undefined, never zero).
struct FieldMaps {
  int side = 0;
  long samples = 0;
  std::vector<double> number_density, area_fraction, velocity_x, velocity_y, temperature;
  std::vector<double> kinetic_xx, kinetic_yy, kinetic_xy;          // sum m (v-u)(v-u) / A
  std::vector<double> contact_xx, contact_xy, contact_yx, contact_yy;  // sum l (x) f / A
  // Every map with its name in the HDF5 file (and in Python's dragsim.Fields), file order.
  std::vector<std::pair<const char*, const std::vector<double>*>> named() const;
};

// Binning by body centre. Velocities are relative to the tracer (v - V_tracer), and
// pressure tensors are positive in compression. A contact between bodies i and j at the
// contact point c (on the line of centres, R_i - delta/2 from i) has the virial
// r_ij (x) f_ij = (r_i - c) (x) f_ij + (c - r_j) (x) f_ij; each body's branch goes to the
// bin of that body's centre, so a grain on the tracer keeps its own short branch and the
// tracer's long one stays with the tracer. A wall contact's whole virial (r_i - c) (x) f goes
// to the body's bin, with c on the wall's plane (the wall has no centre; so the box's mean
// stress is the wall pressure). The tracer and the walls are included.
class FieldObserver : public Observer {
 public:
  explicit FieldObserver(const FieldOptions& options);  // throws InputError on bad options
  long next_step(long now) const override { return steps_.next(now); }
  void begin_run(const std::string& dir, const Simulation& sim, const std::string& replayed_from) override;
  void observe(const std::string& dir, const Simulation& sim) override;
  void end_run(const std::string& dir) override;

  FieldMaps maps() const;
  // Writes FIRST_DIR/fields/fields_<from>_<to>.{h5,xmf,json} (and a PNG when matplotlib is
  // there). Throws InputError when no sample was taken.
  void write(const std::string& first_dir) const;

 private:
  long bin_of(double x, double y) const;
  FieldOptions o_;
  SampleSteps steps_;
  int side_;
  long samples_ = 0;
  std::vector<double> count_, mass_, area_, px_, py_, mvxx_, mvyy_, mvxy_, cxx_, cxy_, cyx_, cyy_;
  std::vector<std::string> runs_, sources_;
  double tracer_diameter_ = 0.0, speed_sum_ = 0.0, run_speed_ = 0.0;
};

// `dragsim fields`: one pass with a FieldObserver. Returns the exit code.
int fields_command(const std::vector<std::string>& dirs, const FieldOptions& options);

}  // namespace dragsim
