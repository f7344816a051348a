// Writers for other tools. Never part of a run's trajectory: states come from checkpoints
// and replays, so any step can be exported long after the run.
#include "tools/src/interop.hpp"

#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "checkpoint/checkpoint.hpp"
#include "engine/simulation.hpp"
#include "tools/src/h5_dataset.hpp"
#include "tools/src/initial_state.hpp"
#include "tools/src/replay_commands.hpp"
#include "tools/src/run_command.hpp"
#include "tools/src/run_directory.hpp"
#include "tools/src/run_driver.hpp"
#include "tools/src/scenario.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

struct LoadedState {
  std::optional<Simulation> sim;
  std::string origin;  // which checkpoint, replayed to which step
};

// A state from a checkpoint file, or from a run directory replayed to `step` (see replay_to).
LoadedState load_state(const std::string& source, long step, int threads, bool stepped) {
  LoadedState loaded;
  if (fs::is_directory(source)) {
    if (step < 0) throw InputError(source + " is a run directory: say which state with --step");
    ReplayedState r = replay_to(source, step, threads, stepped);
    loaded.origin = r.from_path + (step != r.from_meta.step ? " replayed to step " + std::to_string(step) : "");
    loaded.sim.emplace(std::move(r.sim));
    return loaded;
  }
  if (!fs::exists(source)) throw InputError(source + " does not exist");
  if (stepped) throw InputError(source + ": force chains need a run directory to replay from");
  const Checkpoint ckpt = read_checkpoint_or_input_error(source);
  if (step >= 0 && step != ckpt.meta.step)
    throw InputError(source + " holds step " + std::to_string(ckpt.meta.step) + ", not " + std::to_string(step) +
                     ": give the run directory to replay to another step");
  Scenario scenario;
  scenario.apply_text(ckpt.meta.scenario_toml, source + " (stored scenario)");
  loaded.sim.emplace(Simulation::restore(scenario.model(), ckpt.state, ckpt.meta.has_tracer, threads));
  loaded.origin = source;
  return loaded;
}

void check_written(std::ofstream& out, const std::string& path) {
  out.flush();
  if (!out) throw RunFailure("cannot write " + path + " (disk full or not writable?)");
}

// LAMMPS data, atom_style sphere, grains only (the tracer is set up by the scenario), so
// that it round-trips through `dragsim run --initial`.
void write_lammps(const Simulation& sim, const std::string& path, const std::string& origin) {
  const Bodies& b = sim.bodies();
  const std::size_t first = sim.has_tracer() ? 1 : 0;
  std::ofstream out(path);
  out << std::setprecision(17);
  out << "LAMMPS data file from dragsim: " << origin << ", step " << sim.step_count() << " (grains only)\n\n"
      << (b.size() - first) << " atoms\n2 atom types\n\n"
      << 0.0 << " " << sim.model().box_x << " xlo xhi\n"
      << 0.0 << " " << sim.model().box_y << " ylo yhi\n"
      << -0.5 << " " << 0.5 << " zlo zhi\n\nAtoms # sphere\n\n";
  double small = INFINITY;
  for (std::size_t i = first; i < b.size(); ++i) small = std::min(small, b.radius[i]);
  for (std::size_t i = first; i < b.size(); ++i) {
    const double d = 2.0 * b.radius[i];
    const double density = b.mass[i] / (M_PI * b.radius[i] * b.radius[i]);  // LAMMPS density/disc
    out << (i - first + 1) << " " << (b.radius[i] > small ? 2 : 1) << " " << d << " " << density << " " << b.x[i]
        << " " << b.y[i] << " 0 " << b.image_x[i] << " " << b.image_y[i] << " 0\n";
  }
  out << "\nVelocities\n\n";
  for (std::size_t i = first; i < b.size(); ++i)
    out << (i - first + 1) << " " << b.vx[i] << " " << b.vy[i] << " 0 0 0 " << b.omega[i] << "\n";
  check_written(out, path);
}

void write_csv(const Simulation& sim, const std::string& path) {
  const Bodies& b = sim.bodies();
  std::ofstream out(path);
  out << std::setprecision(17) << "id,is_tracer,x,y,diameter,vx,vy,omega,fx,fy,image_x,image_y\n";
  for (std::size_t i = 0; i < b.size(); ++i)
    out << i << "," << (sim.has_tracer() && i == 0) << "," << b.x[i] << "," << b.y[i] << "," << 2.0 * b.radius[i]
        << "," << b.vx[i] << "," << b.vy[i] << "," << b.omega[i] << "," << b.fx[i] << "," << b.fy[i] << ","
        << b.image_x[i] << "," << b.image_y[i] << "\n";
  check_written(out, path);
}

// Legacy VTK polydata: one vertex per body with radius, velocity and spin; ParaView and
// OVITO both read it (use the radius array as the glyph scale).
void write_vtk_points(std::ostream& out, const Simulation& sim, const std::string& title) {
  const Bodies& b = sim.bodies();
  out << std::setprecision(17) << "# vtk DataFile Version 3.0\n" << title << "\nASCII\nDATASET POLYDATA\nPOINTS "
      << b.size() << " double\n";
  for (std::size_t i = 0; i < b.size(); ++i) out << b.x[i] << " " << b.y[i] << " 0\n";
}

void write_vtk(const Simulation& sim, const std::string& path, const std::string& origin) {
  const Bodies& b = sim.bodies();
  std::ofstream out(path);
  write_vtk_points(out, sim, "dragsim state: " + origin + ", step " + std::to_string(sim.step_count()));
  out << "VERTICES " << b.size() << " " << 2 * b.size() << "\n";
  for (std::size_t i = 0; i < b.size(); ++i) out << "1 " << i << "\n";
  out << "POINT_DATA " << b.size() << "\nSCALARS radius double 1\nLOOKUP_TABLE default\n";
  for (double r : b.radius) out << r << "\n";
  out << "SCALARS omega double 1\nLOOKUP_TABLE default\n";
  for (double w : b.omega) out << w << "\n";
  out << "VECTORS velocity double\n";
  for (std::size_t i = 0; i < b.size(); ++i) out << b.vx[i] << " " << b.vy[i] << " 0\n";
  check_written(out, path);
}

// One 1-D dataset of the chains output.
template <class T>
void h5_write(hid_t file, const char* name, const std::vector<T>& v, hid_t type, const std::string& path) {
  write_h5_dataset(file, name, type, v.data(), {static_cast<hsize_t>(v.size())}, path);
}

}  // namespace

int export_command(const std::string& source, long step, const std::string& out, std::string format) {
  if (format.empty()) {
    const std::string ext = fs::path(out).extension().string();
    format = ext == ".data" || ext == ".lmp" ? "lammps" : ext == ".csv" ? "csv" : ext == ".vtk" ? "vtk" : "";
    if (format.empty())
      throw InputError("cannot tell the format of " + out + " from its extension: use .data, .csv or .vtk, or --format");
  }
  if (format != "lammps" && format != "csv" && format != "vtk")
    throw InputError("--format " + format + " is not one of lammps, csv, vtk");
  const fs::path parent = fs::path(out).has_parent_path() ? fs::path(out).parent_path() : fs::path(".");
  if (!fs::is_directory(parent)) throw InputError("cannot write " + out + ": " + parent.string() + " is not a directory");
  LoadedState s = load_state(source, step, 1, false);
  // Written beside the target and renamed over it, so a failure never leaves half a file.
  const std::string tmp = out + ".tmp";
  try {
    if (format == "lammps") write_lammps(*s.sim, tmp, s.origin);
    if (format == "csv") write_csv(*s.sim, tmp);
    if (format == "vtk") write_vtk(*s.sim, tmp, s.origin);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  std::error_code ec;
  fs::rename(tmp, out, ec);
  if (ec) throw RunFailure("cannot rename " + tmp + " to " + out + ": " + ec.message());
  std::printf("exported %s (step %ld) as %s to %s\n", s.origin.c_str(), s.sim->step_count(), format.c_str(), out.c_str());
  return 0;
}

int chains_command(const std::string& dir, long step, int threads) {
  if (!fs::is_directory(dir)) throw InputError("run directory " + dir + " does not exist");
  LoadedState s = load_state(dir, step, threads, true);
  const Simulation& sim = *s.sim;
  std::vector<ChainContact> chain;
  sim.force_chain(chain);
  const fs::path base = fs::path(dir) / "chains" / ("step_" + std::to_string(step));
  fs::create_directories(base.parent_path());

  // Coordination: contacts per grain, with and without rattlers (grains with < 2 contacts).
  const Bodies& b = sim.bodies();
  std::vector<int> contacts(b.size(), 0);
  std::vector<std::uint32_t> first, second;
  std::vector<double> fn, ft;
  double sum_fn = 0.0;
  for (const ChainContact& c : chain) {
    ++contacts[c.first];
    ++contacts[c.second];
    first.push_back(c.first);
    second.push_back(c.second);
    fn.push_back(c.normal_force);
    ft.push_back(c.tangential_force);
    sum_fn += std::fabs(c.normal_force);
  }
  const std::size_t grains_begin = sim.has_tracer() ? 1 : 0;
  long links = 0, non_rattlers = 0, non_rattler_links = 0;
  for (std::size_t i = grains_begin; i < b.size(); ++i) {
    links += contacts[i];
    if (contacts[i] >= 2) {
      ++non_rattlers;
      non_rattler_links += contacts[i];
    }
  }
  const double grains = static_cast<double>(b.size() - grains_begin);
  const double mean_fn = chain.empty() ? 0.0 : sum_fn / chain.size();
  // P(f): histogram of |f_n| / <|f_n|> in 0.25-wide bins up to 5.
  std::vector<long> histogram(20, 0);
  for (double f : fn)
    if (mean_fn > 0.0) histogram[std::min<std::size_t>(19, static_cast<std::size_t>(std::fabs(f) / mean_fn / 0.25))]++;

  {  // HDF5
    const std::string path = base.string() + ".h5";
    const hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    if (file < 0) throw RunFailure("cannot create " + path);
    h5_write(file, "first", first, H5T_NATIVE_UINT32, path);
    h5_write(file, "second", second, H5T_NATIVE_UINT32, path);
    h5_write(file, "normal_force", fn, H5T_NATIVE_DOUBLE, path);
    h5_write(file, "tangential_force", ft, H5T_NATIVE_DOUBLE, path);
    h5_write(file, "x", b.x, H5T_NATIVE_DOUBLE, path);
    h5_write(file, "y", b.y, H5T_NATIVE_DOUBLE, path);
    h5_write(file, "radius", b.radius, H5T_NATIVE_DOUBLE, path);
    H5Fclose(file);
  }
  {  // VTK: bodies as points, contacts as lines carrying their forces
    const std::string path = base.string() + ".vtk";
    std::ofstream out(path);
    write_vtk_points(out, sim, "dragsim force chains: " + s.origin);
    out << "LINES " << chain.size() << " " << 3 * chain.size() << "\n";
    for (const ChainContact& c : chain) out << "2 " << c.first << " " << c.second << "\n";
    out << "CELL_DATA " << chain.size() << "\nSCALARS normal_force double 1\nLOOKUP_TABLE default\n";
    for (double f : fn) out << f << "\n";
    out << "SCALARS tangential_force double 1\nLOOKUP_TABLE default\n";
    for (double f : ft) out << f << "\n";
    out << "POINT_DATA " << b.size() << "\nSCALARS radius double 1\nLOOKUP_TABLE default\n";
    for (double r : b.radius) out << r << "\n";
    check_written(out, path);
  }
  {  // CSV of the contacts, with the segment ends (minimum image) for plotting
    const std::string path = base.string() + ".csv";
    std::ofstream out(path);
    out << std::setprecision(17) << "first,second,normal_force,tangential_force,x1,y1,x2,y2\n";
    for (const ChainContact& c : chain) {
      double dx, dy;
      sim.separation(c.second, c.first, dx, dy);
      out << c.first << "," << c.second << "," << c.normal_force << "," << c.tangential_force << "," << b.x[c.first]
          << "," << b.y[c.first] << "," << b.x[c.first] + dx << "," << b.y[c.first] + dy << "\n";
    }
    check_written(out, path);
  }
  nlohmann::ordered_json j;
  j["step"] = step;
  j["source"] = s.origin;
  j["contacts"] = chain.size();
  j["coordination_number"] = links / grains;
  j["coordination_number_without_rattlers"] = non_rattlers ? static_cast<double>(non_rattler_links) / non_rattlers : 0.0;
  j["rattler_fraction"] = 1.0 - non_rattlers / grains;
  j["mean_normal_force"] = mean_fn;
  j["P_f"] = {{"bin_width", 0.25}, {"variable", "|f_n| / <|f_n|>, last bin open"}, {"counts", histogram}};
  write_file_atomically(base.string() + ".json", j.dump(2) + "\n");

  // The picture, when Debian's matplotlib is there (line width proportional to |f_n|).
  const fs::path script = fs::path(DRAGSIM_SOURCE_DIR) / "tools" / "plot_chains.py";
  if (fs::exists("/usr/bin/python3") && fs::exists(script)) {
    if (run_program({"/usr/bin/python3", script.string(), base.string() + ".csv", base.string() + ".png",
                     std::to_string(sim.model().box_x), std::to_string(sim.model().box_y)}) != 0)
      std::fprintf(stderr, "note: no PNG (matplotlib missing?)\n");
  }
  std::printf("force chains at step %ld from %s: %zu contacts, Z = %.3f (%.3f without rattlers), written to %s.*\n",
              step, s.origin.c_str(), chain.size(), links / grains, j["coordination_number_without_rattlers"].get<double>(),
              base.c_str());
  return 0;
}

}  // namespace dragsim
