// Surface flow and pressure round the tracer (the paper's Fig. 3): u_r(theta) and
// u_theta(theta) of the grains in the ring D/2 + d/2 < r < D/2 + d, the separation angle
// theta0 with a bootstrap error, and the contact pressure p(theta) on the tracer beside the
// perfect-fluid pressure p_inf + (rho/2) V^2 (1 - 4 sin^2 theta), p_inf = (1 + e) rho V^2,
// with no free parameter. Several run directories (seeds) form an ensemble.
#pragma once
#include <string>
#include <vector>

#include "replay/observer.hpp"

namespace dragsim {

struct SurfaceOptions {
  long from = 0, to = 0;
  long every = 100;
  int bins = 36;  // over [0, pi] after folding about the axis
  std::string out;  // output stem; default DIR/surface/surface_<from>_<to> of the first run
};

// Sums per theta bin for one group of samples (a run, or a time block of it).
struct SurfaceProfile {
  std::vector<double> count, ur, ut, force;
  long samples = 0;
  double speed = 0.0;  // sum over samples of the tracer speed |V|
  double drag = 0.0;   // sum over samples of the contact force on the tracer along +x
  explicit SurfaceProfile(int bins) : count(bins, 0.0), ur(bins, 0.0), ut(bins, 0.0), force(bins, 0.0) {}
  void add(const SurfaceProfile& other);
};

class SurfaceObserver : public Observer {
 public:
  // `runs`: how many runs the pass will replay (one run is bootstrapped over time blocks).
  SurfaceObserver(const SurfaceOptions& options, std::size_t runs);  // throws InputError on bad options
  long next_step(long now) const override { return steps_.next(now); }
  void begin_run(const std::string& dir, const Simulation& sim, const std::string& replayed_from) override;
  void observe(const std::string& dir, const Simulation& sim) override;
  void end_run(const std::string& dir) override;
  // Writes the CSV, JSON and PNG (stem: options.out, or FIRST_DIR/surface/surface_<from>_<to>).
  void write(const std::string& first_dir) const;

 private:
  SurfaceOptions o_;
  SampleSteps steps_;
  std::vector<SurfaceProfile> groups_;  // runs, or ten time blocks of a single run
  SurfaceProfile current_;
  std::vector<std::string> runs_;
  long per_block_ = 1, in_block_ = 0;
  bool single_run_;
  double tracer_radius_ = 0.0, r_in_ = 0.0, r_out_ = 0.0;
  double phi_sum_ = 0.0, e_sum_ = 0.0;  // area fraction and grain-tracer restitution, per run
};

int surface_command(const std::vector<std::string>& dirs, const SurfaceOptions& options);

}  // namespace dragsim
