#include "replay/chains.hpp"

#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "replay/h5_dataset.hpp"
#include "replay/subprocess.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

template <class T, class Allocator>
void h5_write(hid_t file, const char* name, const std::vector<T, Allocator>& v, hid_t type, const std::string& path) {
  write_h5_dataset(file, name, type, v.data(), {static_cast<hsize_t>(v.size())}, path);
}

void write_text(const std::string& path, const std::ostringstream& text) { write_file_atomically(path, text.str()); }

}  // namespace

ChainColumns chain_columns(const std::vector<ChainContact>& chain) {
  ChainColumns c;
  for (const ChainContact& contact : chain) {
    c.first.push_back(contact.first);
    c.second.push_back(contact.second);
    c.normal_force.push_back(contact.normal_force);
    c.tangential_force.push_back(contact.tangential_force);
  }
  return c;
}

ChainStatistics chain_statistics(const std::vector<ChainContact>& chain, std::size_t bodies, bool has_tracer) {
  ChainStatistics s;
  s.contacts = chain.size();
  std::vector<int> contacts(bodies, 0);
  double sum_fn = 0.0;
  for (const ChainContact& c : chain) {
    ++contacts[c.first];
    ++contacts[c.second];
    sum_fn += std::fabs(c.normal_force);
  }
  const std::size_t grains_begin = has_tracer ? 1 : 0;
  long links = 0, non_rattlers = 0, non_rattler_links = 0;
  for (std::size_t i = grains_begin; i < bodies; ++i) {
    links += contacts[i];
    if (contacts[i] >= 2) {
      ++non_rattlers;
      non_rattler_links += contacts[i];
    }
  }
  const double grains = static_cast<double>(bodies - grains_begin);
  s.coordination = grains > 0 ? links / grains : 0.0;
  s.coordination_without_rattlers = non_rattlers ? static_cast<double>(non_rattler_links) / non_rattlers : 0.0;
  s.rattler_fraction = grains > 0 ? 1.0 - non_rattlers / grains : 0.0;
  s.mean_normal_force = chain.empty() ? 0.0 : sum_fn / chain.size();
  if (s.mean_normal_force > 0.0)
    for (const ChainContact& c : chain)
      s.force_histogram[std::min<std::size_t>(
          19, static_cast<std::size_t>(std::fabs(c.normal_force) / s.mean_normal_force / 0.25))]++;
  return s;
}

void ChainObserver::observe(const std::string& dir, const Simulation& sim) {
  const long step = sim.step_count();
  // Named by run and step only: replay gives the same bits from whichever checkpoint it began.
  const std::string origin = dir + ", step " + std::to_string(step) + " (by replay)";
  std::vector<ChainContact> chain;
  sim.force_chain(chain);
  const Bodies& b = sim.bodies();
  const ChainStatistics stats = chain_statistics(chain, b.size(), sim.has_tracer());
  const fs::path base = fs::path(dir) / "chains" / ("step_" + std::to_string(step));
  fs::create_directories(base.parent_path());
  const ChainColumns columns = chain_columns(chain);
  // Plain references, not a structured binding: clang 14 cannot capture those in a lambda.
  const std::vector<std::uint32_t>& first = columns.first;
  const std::vector<std::uint32_t>& second = columns.second;
  const std::vector<double>& fn = columns.normal_force;
  const std::vector<double>& ft = columns.tangential_force;
  const std::string h5 = base.string() + ".h5";
  write_file_atomically(h5, [&](const std::string& tmp) {
    H5OutputFile file(tmp, h5);
    h5_write(file.id(), "first", first, H5T_NATIVE_UINT32, h5);
    h5_write(file.id(), "second", second, H5T_NATIVE_UINT32, h5);
    h5_write(file.id(), "normal_force", fn, H5T_NATIVE_DOUBLE, h5);
    h5_write(file.id(), "tangential_force", ft, H5T_NATIVE_DOUBLE, h5);
    h5_write(file.id(), "x", b.x, H5T_NATIVE_DOUBLE, h5);
    h5_write(file.id(), "y", b.y, H5T_NATIVE_DOUBLE, h5);
    h5_write(file.id(), "radius", b.radius, H5T_NATIVE_DOUBLE, h5);
    file.close();
  });
  {  // VTK: bodies as points, contacts as lines carrying their forces
    std::ostringstream out;
    out << std::setprecision(17) << "# vtk DataFile Version 3.0\ndragsim force chains: " << origin
        << "\nASCII\nDATASET POLYDATA\nPOINTS " << b.size() << " double\n";
    for (std::size_t i = 0; i < b.size(); ++i) out << b.x[i] << " " << b.y[i] << " 0\n";
    out << "LINES " << chain.size() << " " << 3 * chain.size() << "\n";
    for (const ChainContact& c : chain) out << "2 " << c.first << " " << c.second << "\n";
    out << "CELL_DATA " << chain.size() << "\nSCALARS normal_force double 1\nLOOKUP_TABLE default\n";
    for (double f : fn) out << f << "\n";
    out << "SCALARS tangential_force double 1\nLOOKUP_TABLE default\n";
    for (double f : ft) out << f << "\n";
    out << "POINT_DATA " << b.size() << "\nSCALARS radius double 1\nLOOKUP_TABLE default\n";
    for (double r : b.radius) out << r << "\n";
    write_text(base.string() + ".vtk", out);
  }
  {  // CSV of the contacts, with the segment ends (minimum image) for plotting
    std::ostringstream out;
    out << std::setprecision(17) << "first,second,normal_force,tangential_force,x1,y1,x2,y2\n";
    for (const ChainContact& c : chain) {
      double dx, dy;
      sim.separation(c.second, c.first, dx, dy);
      out << c.first << "," << c.second << "," << c.normal_force << "," << c.tangential_force << "," << b.x[c.first]
          << "," << b.y[c.first] << "," << b.x[c.first] + dx << "," << b.y[c.first] + dy << "\n";
    }
    write_text(base.string() + ".csv", out);
  }
  nlohmann::ordered_json j;
  j["step"] = step;
  j["source"] = origin;
  j["contacts"] = stats.contacts;
  j["coordination_number"] = stats.coordination;
  j["coordination_number_without_rattlers"] = stats.coordination_without_rattlers;
  j["rattler_fraction"] = stats.rattler_fraction;
  j["mean_normal_force"] = stats.mean_normal_force;
  j["P_f"] = {{"bin_width", 0.25}, {"variable", "|f_n| / <|f_n|>, last bin open"}, {"counts", stats.force_histogram}};
  write_file_atomically(base.string() + ".json", j.dump(2) + "\n");
  // The picture (line width proportional to |f_n|).
  draw_plot("plot_chains.py", {base.string() + ".csv", base.string() + ".png", std::to_string(sim.model().box_x),
                               std::to_string(sim.model().box_y)});
  std::printf("force chains at step %ld of %s: %zu contacts, Z = %.3f (%.3f without rattlers), written to %s.*\n",
              step, dir.c_str(), chain.size(), stats.coordination, stats.coordination_without_rattlers, base.c_str());
  ++written_;
}

int chains_command(const std::string& dir, long step, int threads) {
  if (step < 1) throw InputError("force chains need a replayed step: give --step >= 1 (step " + std::to_string(step) +
                                 " has no force evaluation to replay to)");
  ChainObserver chains(SampleSteps{step, step, 1});
  replay_pass({dir}, step, step, threads, {&chains});
  return 0;
}

}  // namespace dragsim
