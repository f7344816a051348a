// Binning (not a smoothing kernel): a body counts in the bin of its centre, and each contact
// puts half of its virial r_ij (x) f_ij into the bin of each of its two bodies. Velocities
// are taken in the tracer's frame (v - V_tracer). Stress is given as a pressure tensor,
// positive in compression: P = (1/A) [sum m (v-u)(v-u) + sum over contacts 1/2 r_ij (x) f_ij].
#include "tools/src/fields.hpp"

#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

#include "engine/simulation.hpp"
#include "tools/src/h5_dataset.hpp"
#include "tools/src/initial_state.hpp"
#include "tools/src/replay_commands.hpp"
#include "tools/src/run_command.hpp"
#include "tools/src/run_directory.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

struct Accumulators {
  int n;  // bins per side
  std::vector<double> count, mass, area, px, py, mvxx, mvyy, mvxy, cxx, cxy, cyx, cyy;
  explicit Accumulators(int side) : n(side) {
    for (auto* v : {&count, &mass, &area, &px, &py, &mvxx, &mvyy, &mvxy, &cxx, &cxy, &cyx, &cyy})
      v->assign(static_cast<std::size_t>(side) * side, 0.0);
  }
};

}  // namespace

int fields_command(const std::vector<std::string>& dirs, const FieldOptions& o) {
  if (dirs.empty()) throw InputError("fields: give at least one run directory");
  if (!(o.bin > 0.0) || !(o.half_width > o.bin))
    throw InputError("fields: need bin > 0 and half-width > bin (got " + std::to_string(o.bin) + ", " +
                     std::to_string(o.half_width) + ")");
  if (o.every < 1 || o.to < o.from) throw InputError("fields: need --every >= 1 and --to >= --from");
  const int side = static_cast<int>(std::lround(2.0 * o.half_width / o.bin));
  Accumulators acc(side);
  long samples = 0;
  double tracer_diameter = 0.0, v_tracer = 0.0;
  std::vector<std::string> sources;
  auto bin_of = [&](double x, double y) -> long {
    const int ix = static_cast<int>(std::floor((x + o.half_width) / o.bin));
    const int iy = static_cast<int>(std::floor((y + o.half_width) / o.bin));
    return (ix < 0 || iy < 0 || ix >= side || iy >= side) ? -1L : static_cast<long>(iy) * side + ix;
  };
  // The ensemble: every run (seed) adds its samples to the same bins.
  for (const std::string& dir : dirs) {
    // Forces must come from a real step, so the replay starts strictly before the window.
    ReplayedState r = replay_to(dir, std::max(o.from, 1L), o.threads, true);
    Simulation& sim = r.sim;
    sources.push_back(r.from_path);
    if (!sim.has_tracer()) throw InputError(dir + " has no tracer: fields are taken in the tracer's frame");
    std::vector<ChainContact> chain;
    auto relative = [&](std::size_t i, double& x, double& y) { sim.separation(i, 0, x, y); };
    for (long step = first_sampled_step(sim.step_count(), o.from, o.every); step <= o.to; step += o.every) {
      if (step > sim.step_count()) sim.advance(step - sim.step_count());
      ++samples;
      const Bodies& b = sim.bodies();
      const double vtx = b.vx[0], vty = b.vy[0];
      for (std::size_t i = 1; i < b.size(); ++i) {
        double x, y;
        relative(i, x, y);
        const long k = bin_of(x, y);
        if (k < 0) continue;
        const double vx = b.vx[i] - vtx, vy = b.vy[i] - vty, mass = b.mass[i];
        acc.count[k] += 1.0;
        acc.mass[k] += mass;
        acc.area[k] += M_PI * b.radius[i] * b.radius[i];
        acc.px[k] += mass * vx;
        acc.py[k] += mass * vy;
        acc.mvxx[k] += mass * vx * vx;
        acc.mvyy[k] += mass * vy * vy;
        acc.mvxy[k] += mass * vx * vy;
      }
      sim.force_chain(chain);
      for (const ChainContact& c : chain) {
        if (c.first == 0 || c.second == 0) continue;  // the tracer's own contacts: surface, not bulk
        double dx, dy;
        sim.separation(c.first, c.second, dx, dy);
        const double r = std::sqrt(dx * dx + dy * dy);
        const double nx = dx / r, ny = dy / r, tx = -ny, ty = nx;
        const double fx = c.normal_force * nx + c.tangential_force * tx;  // on first, from second
        const double fy = c.normal_force * ny + c.tangential_force * ty;
        for (std::uint32_t body : {c.first, c.second}) {
          double x, y;
          relative(body, x, y);
          const long k = bin_of(x, y);
          if (k < 0) continue;
          acc.cxx[k] += 0.5 * dx * fx;
          acc.cxy[k] += 0.5 * dx * fy;
          acc.cyx[k] += 0.5 * dy * fx;
          acc.cyy[k] += 0.5 * dy * fy;
        }
      }
    }
    tracer_diameter = 2.0 * sim.bodies().radius[0];
    v_tracer += -sim.bodies().vx[0] / dirs.size();  // the mean tracer speed at the window's end
  }
  if (samples == 0) throw InputError("fields: no sample in the window");

  // Averages per bin and sample; bins no grain visited are NaN (undefined), never zero.
  const std::size_t cells = acc.count.size();
  const double cell_area = o.bin * o.bin;
  std::vector<double> density(cells), phi(cells), ux(cells, NAN), uy(cells, NAN), temperature(cells, NAN);
  std::vector<double> pkxx(cells), pkyy(cells), pkxy(cells), pcxx(cells), pcxy(cells), pcyx(cells), pcyy(cells);
  for (std::size_t k = 0; k < cells; ++k) {
    const double norm = 1.0 / (samples * cell_area);
    density[k] = acc.count[k] * norm;
    phi[k] = acc.area[k] * norm;
    pcxx[k] = acc.cxx[k] * norm;
    pcxy[k] = acc.cxy[k] * norm;
    pcyx[k] = acc.cyx[k] * norm;
    pcyy[k] = acc.cyy[k] * norm;
    if (acc.mass[k] <= 0.0) {
      pkxx[k] = pkyy[k] = pkxy[k] = NAN;
      continue;
    }
    ux[k] = acc.px[k] / acc.mass[k];
    uy[k] = acc.py[k] / acc.mass[k];
    // Fluctuations about the bin's mean flow: sum m (v-u)(v-u) = sum m v v - M u u.
    const double fxx = acc.mvxx[k] - acc.mass[k] * ux[k] * ux[k];
    const double fyy = acc.mvyy[k] - acc.mass[k] * uy[k] * uy[k];
    const double fxy = acc.mvxy[k] - acc.mass[k] * ux[k] * uy[k];
    pkxx[k] = fxx * norm;
    pkyy[k] = fyy * norm;
    pkxy[k] = fxy * norm;
    temperature[k] = 0.5 * (fxx + fyy) / acc.count[k];  // 2D: T = <m |v-u|^2> / 2 per grain
  }

  const fs::path out_dir = fs::path(dirs[0]) / "fields";
  fs::create_directories(out_dir);
  const std::string stem = "fields_" + std::to_string(o.from) + "_" + std::to_string(o.to);
  const std::string h5 = (out_dir / (stem + ".h5")).string();
  const hid_t file = H5Fcreate(h5.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (file < 0) throw RunFailure("cannot create " + h5);
  const std::vector<std::pair<const char*, const std::vector<double>*>> datasets = {
      {"number_density", &density}, {"area_fraction", &phi},   {"velocity_x", &ux},
      {"velocity_y", &uy},          {"temperature", &temperature}, {"kinetic_pressure_xx", &pkxx},
      {"kinetic_pressure_yy", &pkyy}, {"kinetic_pressure_xy", &pkxy}, {"contact_pressure_xx", &pcxx},
      {"contact_pressure_xy", &pcxy}, {"contact_pressure_yx", &pcyx}, {"contact_pressure_yy", &pcyy}};
  const hsize_t n = static_cast<hsize_t>(side);
  for (const auto& [name, values] : datasets)  // [iy][ix]
    write_h5_dataset(file, name, H5T_NATIVE_DOUBLE, values->data(), {n, n}, h5);
  H5Fclose(file);

  // XDMF companion: a 2D co-rectilinear mesh of cell-centred attributes, for ParaView.
  {
    std::ofstream x(out_dir / (stem + ".xmf"));
    x << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n  <Grid Name=\"fields\" GridType=\"Uniform\">\n"
      << "   <Topology TopologyType=\"2DCoRectMesh\" Dimensions=\"" << side + 1 << " " << side + 1 << "\"/>\n"
      << "   <Geometry GeometryType=\"ORIGIN_DXDY\">\n"
      << "    <DataItem Dimensions=\"2\" Format=\"XML\">" << -o.half_width << " " << -o.half_width << "</DataItem>\n"
      << "    <DataItem Dimensions=\"2\" Format=\"XML\">" << o.bin << " " << o.bin << "</DataItem>\n   </Geometry>\n";
    for (const auto& [name, values] : datasets)
      x << "   <Attribute Name=\"" << name << "\" Center=\"Cell\">\n    <DataItem Dimensions=\"" << side << " " << side
        << "\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << stem << ".h5:/" << name
        << "</DataItem>\n   </Attribute>\n";
    x << "  </Grid>\n </Domain>\n</Xdmf>\n";
  }
  nlohmann::ordered_json j;
  j["window"] = {o.from, o.to};
  j["samples"] = samples;
  j["every"] = o.every;
  j["bin"] = o.bin;
  j["half_width"] = o.half_width;
  j["method"] = "binning by body centre; contact virial split half to each body's bin; tracer frame; pressure "
                "tensors positive in compression";
  j["runs"] = dirs;
  j["tracer_diameter"] = tracer_diameter;
  j["tracer_speed_at_end"] = v_tracer;
  j["replayed_from"] = sources;
  write_file_atomically(out_dir / (stem + ".json"), j.dump(2) + "\n");
  const fs::path script = fs::path(DRAGSIM_SOURCE_DIR) / "tools" / "plot_fields.py";
  if (fs::exists("/usr/bin/python3") && fs::exists(script)) {
    if (run_program({"/usr/bin/python3", script.string(), h5, (out_dir / (stem + ".json")).string(),
                     (out_dir / (stem + ".png")).string()}) != 0)
      std::fprintf(stderr, "note: no PNG (h5py or matplotlib missing?)\n");
  }
  std::printf("fields over steps %ld..%ld (%ld samples) written to %s.*\n", o.from, o.to, samples,
              (out_dir / stem).c_str());
  return 0;
}

}  // namespace dragsim
