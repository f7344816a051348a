// Writers for other tools. Never part of a run's trajectory: states come from checkpoints
// and replays, so any step can be exported long after the run.
#include "tools/src/export.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/checkpoint.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/restore.hpp"
#include "checkpoint/run_directory.hpp"
#include "engine/simulation.hpp"
#include "replay/replay.hpp"
#include "tools/src/trajectory_export.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

struct LoadedState {
  std::optional<Simulation> sim;
  std::string origin;  // which checkpoint, replayed to which step
};

// A state from a checkpoint file, or from a run directory replayed to `step` (see replay_to).
LoadedState load_state(const std::string& source, long step, int threads) {
  LoadedState loaded;
  if (fs::is_directory(source)) {
    if (step < 0) throw InputError(source + " is a run directory: say which state with --step");
    ReplayedState r = replay_to(source, step, threads);
    loaded.origin = r.from_path + (step != r.from_meta.step ? " replayed to step " + std::to_string(step) : "");
    loaded.sim.emplace(std::move(r.sim));
    return loaded;
  }
  if (!fs::exists(source)) throw InputError(source + " does not exist");
  Checkpoint ckpt = read_checkpoint_or_input_error(source);
  if (step >= 0 && step != ckpt.meta.step)
    throw InputError(source + " holds step " + std::to_string(ckpt.meta.step) + ", not " + std::to_string(step) +
                     ": give the run directory to replay to another step");
  loaded.sim.emplace(restore_simulation(std::move(ckpt), threads, source));
  loaded.origin = source;
  return loaded;
}

// Closes the file, checking the close too (NFS reports write errors there).
void check_written(std::ofstream& out, const std::string& path) {
  out.close();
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

std::string format_of_extension(const std::string& out) {
  const std::string ext = fs::path(out).extension().string();
  if (ext == ".data" || ext == ".lmp") return "lammps";
  for (const char* f : {"csv", "vtk", "gsd", "h5md", "pvd"})
    if (ext == std::string(".") + f) return f;
  return "";
}

bool is_trajectory_format(const std::string& format) { return format == "gsd" || format == "h5md" || format == "pvd"; }

// A window of a run directory as a trajectory: every refusal before the replay starts.
int export_window(const std::string& source, long step, const std::string& out, const std::string& format,
                  const ExportWindow& window) {
  if (!is_trajectory_format(format))
    throw InputError("--from/--to/--every export a trajectory: write it as .gsd, .h5md or .pvd, not " + out);
  if (step >= 0) throw InputError("give --step for one state or --from/--to for a trajectory, not both");
  if (window.from < 0 || window.to < 0) throw InputError("a trajectory needs both --from and --to");
  if (!fs::is_directory(source)) {
    if (fs::exists(source))
      throw InputError(source + " is a file (a checkpoint holds one state): give the run directory to export a "
                       "window of steps");
    throw InputError("run directory " + source + " does not exist");
  }
  const SampleSteps steps{window.from, window.to, window.every < 0 ? 100 : window.every};
  if (steps.from < 1)
    throw InputError("the window must start at step 1 or later (--from " + std::to_string(steps.from) +
                     "): a state needs the forces of a replayed step, and step 0 has none");
  if (steps.to < steps.from)
    throw InputError("the window is empty: --to " + std::to_string(steps.to) + " is before --from " +
                     std::to_string(steps.from));
  const RunDirectory run(source);
  if (!fs::exists(run.record())) throw InputError(source + " is not a run directory (no run.json)");
  const long last = run.read_record().target_step;
  if (steps.to > last)
    throw InputError("the window ends at step " + std::to_string(steps.to) + ", beyond the run's last step " +
                     std::to_string(last) + " (" + run.record().string() + ")");
  const TrajectoryFormat f =
      format == "gsd" ? TrajectoryFormat::gsd : format == "h5md" ? TrajectoryFormat::h5md : TrajectoryFormat::pvd;
  export_trajectory(source, steps, out, f);
  return 0;
}

}  // namespace

int export_command(const std::string& source, long step, const std::string& out, std::string format,
                   const ExportWindow& window) {
  if (format.empty()) {
    format = format_of_extension(out);
    if (format.empty())
      throw InputError("cannot tell the format of " + out + " from its extension: use .data, .csv or .vtk for a "
                       "state, .gsd, .h5md or .pvd for a trajectory (--from/--to), or --format");
  }
  if (format != "lammps" && format != "csv" && format != "vtk" && !is_trajectory_format(format))
    throw InputError("--format " + format + " is not one of lammps, csv, vtk (a state) or gsd, h5md, pvd (a trajectory)");
  if (window.given()) return export_window(source, step, out, format, window);
  if (is_trajectory_format(format))
    throw InputError(out + " is a trajectory format: give the run directory with --from and --to (and --every)");
  const fs::path parent = fs::path(out).has_parent_path() ? fs::path(out).parent_path() : fs::path(".");
  if (!fs::is_directory(parent)) throw InputError("cannot write " + out + ": " + parent.string() + " is not a directory");
  LoadedState s = load_state(source, step, 1);
  // The one crash-safe write: a failure never leaves half a file, and a crash never a partial one.
  write_file_atomically(out, [&](const std::string& tmp) {
    if (format == "lammps") write_lammps(*s.sim, tmp, s.origin);
    if (format == "csv") write_csv(*s.sim, tmp);
    if (format == "vtk") write_vtk(*s.sim, tmp, s.origin);
  });
  std::printf("exported %s (step %ld) as %s to %s\n", s.origin.c_str(), s.sim->step_count(), format.c_str(), out.c_str());
  return 0;
}

}  // namespace dragsim
