// Force chains: the contact network at a step, rebuilt by replay, with every touching pair's
// normal and tangential force, the coordination number with and without rattlers, and P(f).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "replay/observer.hpp"

namespace dragsim {

// The network's statistics. Rattlers are grains (not the tracer) with fewer than two
// contacts; P(f) counts |f_n| / <|f_n|> in 0.25-wide bins, the last (from 4.75) open.
struct ChainStatistics {
  std::size_t contacts = 0;
  double coordination = 0.0;                  // contact ends per grain
  double coordination_without_rattlers = 0.0;  // contact ends per non-rattler grain
  double rattler_fraction = 0.0;
  double mean_normal_force = 0.0;             // <|f_n|>
  std::vector<long> force_histogram = std::vector<long>(20, 0);
};
ChainStatistics chain_statistics(const std::vector<ChainContact>& chain, std::size_t bodies, bool has_tracer);

// The network as columns (the HDF5 file's datasets, Python's arrays), in the chain's order.
struct ChainColumns {
  std::vector<std::uint32_t> first, second;
  std::vector<double> normal_force, tangential_force;
};
ChainColumns chain_columns(const std::vector<ChainContact>& chain);

// Writes DIR/chains/step_K.{h5,vtk,csv,json} (and .png when matplotlib is there) at every
// wanted step. Equal, bitwise, to a force-chain frame the live run wrote at K.
class ChainObserver : public Observer {
 public:
  explicit ChainObserver(SampleSteps steps) : steps_(steps) {}
  long next_step(long now) const override { return steps_.next(now); }
  void observe(const std::string& dir, const Simulation& sim) override;
  long written() const { return written_; }

 private:
  SampleSteps steps_;
  long written_ = 0;
};

// `dragsim chains DIR --step K`: a pass over [K, K]. Returns the exit code.
int chains_command(const std::string& dir, long step, int threads);

}  // namespace dragsim
