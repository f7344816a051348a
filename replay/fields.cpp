// The fields observer (fields.hpp).
#include "replay/fields.hpp"

#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "replay/h5_dataset.hpp"
#include "replay/subprocess.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {
constexpr int kMaxSide = 4096;  // 16.8 million bins, 1.6 GB of sums: far past any tracer's frame
}  // namespace

FieldObserver::FieldObserver(const FieldOptions& o) : o_(o), steps_{o.from, o.to, o.every} {
  if (!(o.bin > 0.0) || !(o.half_width > o.bin))
    throw InputError("fields: need bin > 0 and half-width > bin (got " + std::to_string(o.bin) + ", " +
                     std::to_string(o.half_width) + ")");
  if (o.every < 1 || o.to < o.from) throw InputError("fields: need --every >= 1 and --to >= --from");
  const double ratio = 2.0 * o.half_width / o.bin;
  if (!(ratio <= kMaxSide))
    throw InputError("fields: --half-width " + std::to_string(o.half_width) + " over --bin " + std::to_string(o.bin) +
                     " makes " + std::to_string(ratio) + " bins a side; at most " + std::to_string(kMaxSide));
  side_ = static_cast<int>(std::lround(ratio));
  for (auto* v : {&count_, &mass_, &area_, &px_, &py_, &mvxx_, &mvyy_, &mvxy_, &cxx_, &cxy_, &cyx_, &cyy_})
    v->assign(static_cast<std::size_t>(side_) * side_, 0.0);
}

long FieldObserver::bin_of(double x, double y) const {
  const int ix = static_cast<int>(std::floor((x + o_.half_width) / o_.bin));
  const int iy = static_cast<int>(std::floor((y + o_.half_width) / o_.bin));
  return (ix < 0 || iy < 0 || ix >= side_ || iy >= side_) ? -1L : static_cast<long>(iy) * side_ + ix;
}

void FieldObserver::begin_run(const std::string& dir, const Simulation& sim, const std::string& replayed_from) {
  if (!sim.has_tracer()) throw InputError(dir + " has no tracer: fields are taken in the tracer's frame");
  if (!runs_.empty() && 2.0 * sim.bodies().radius[0] != tracer_diameter_)
    throw InputError(dir + " has another tracer diameter than " + runs_.front() + ": an ensemble is one scene");
  runs_.push_back(dir);
  sources_.push_back(replayed_from);
  tracer_diameter_ = 2.0 * sim.bodies().radius[0];
}

void FieldObserver::observe(const std::string&, const Simulation& sim) {
  ++samples_;
  const Bodies& b = sim.bodies();
  const double vtx = b.vx[0], vty = b.vy[0];
  run_speed_ = -vtx;
  for (std::size_t i = 1; i < b.size(); ++i) {
    double x, y;
    sim.separation(static_cast<std::uint32_t>(i), 0, x, y);
    const long k = bin_of(x, y);
    if (k < 0) continue;
    const double vx = b.vx[i] - vtx, vy = b.vy[i] - vty, mass = b.mass[i];
    count_[k] += 1.0;
    mass_[k] += mass;
    area_[k] += M_PI * b.radius[i] * b.radius[i];
    px_[k] += mass * vx;
    py_[k] += mass * vy;
    mvxx_[k] += mass * vx * vx;
    mvyy_[k] += mass * vy * vy;
    mvxy_[k] += mass * vx * vy;
  }
  // One branch l (x) f of a contact into the bin of the body at the branch's start.
  auto add_branch = [&](std::uint32_t body, double lx, double ly, double fx, double fy) {
    double x, y;
    sim.separation(body, 0, x, y);
    const long k = bin_of(x, y);
    if (k < 0) return;
    cxx_[k] += lx * fx;
    cxy_[k] += lx * fy;
    cyx_[k] += ly * fx;
    cyy_[k] += ly * fy;
  };
  std::vector<ChainContact> chain;
  sim.force_chain(chain);
  for (const ChainContact& c : chain) {
    double dx, dy;
    sim.separation(c.first, c.second, dx, dy);
    const double r = std::sqrt(dx * dx + dy * dy);
    const double nx = dx / r, ny = dy / r, tx = -ny, ty = nx;
    const double fx = c.normal_force * nx + c.tangential_force * tx;  // on first, from second
    const double fy = c.normal_force * ny + c.tangential_force * ty;
    const double half_overlap = 0.5 * (b.radius[c.first] + b.radius[c.second] - r);
    const double li = b.radius[c.first] - half_overlap;  // |r_first - c|
    const double lj = r - li;                             // |c - r_second|
    add_branch(c.first, li * nx, li * ny, fx, fy);
    add_branch(c.second, lj * nx, lj * ny, fx, fy);
  }
  std::vector<WallContact> walls;
  sim.wall_contacts(walls);
  for (const WallContact& w : walls) {
    const bool bottom = w.wall == kBottomWall;
    const double ny = bottom ? 1.0 : -1.0;  // n points from the wall into the body
    const double fx = -ny * w.tangential_force, fy = ny * w.normal_force;  // t = e_z x n = (-n_y, 0)
    const double ly = bottom ? b.y[w.body] : b.y[w.body] - sim.model().box_y;  // r_i - c
    add_branch(w.body, 0.0, ly, fx, fy);
  }
}

void FieldObserver::end_run(const std::string&) { speed_sum_ += run_speed_; }

FieldMaps FieldObserver::maps() const {
  FieldMaps m;
  m.side = side_;
  m.samples = samples_;
  const std::size_t cells = count_.size();
  for (auto* v : {&m.number_density, &m.area_fraction, &m.contact_xx, &m.contact_xy, &m.contact_yx, &m.contact_yy})
    v->assign(cells, 0.0);
  for (auto* v : {&m.velocity_x, &m.velocity_y, &m.temperature, &m.kinetic_xx, &m.kinetic_yy, &m.kinetic_xy})
    v->assign(cells, NAN);
  if (samples_ == 0) return m;
  const double norm = 1.0 / (samples_ * o_.bin * o_.bin);
  for (std::size_t k = 0; k < cells; ++k) {
    m.number_density[k] = count_[k] * norm;
    m.area_fraction[k] = area_[k] * norm;
    m.contact_xx[k] = cxx_[k] * norm;
    m.contact_xy[k] = cxy_[k] * norm;
    m.contact_yx[k] = cyx_[k] * norm;
    m.contact_yy[k] = cyy_[k] * norm;
    if (mass_[k] <= 0.0) continue;
    m.velocity_x[k] = px_[k] / mass_[k];
    m.velocity_y[k] = py_[k] / mass_[k];
    // Fluctuations about the bin's mean flow: sum m (v-u)(v-u) = sum m v v - M u u.
    const double fxx = mvxx_[k] - mass_[k] * m.velocity_x[k] * m.velocity_x[k];
    const double fyy = mvyy_[k] - mass_[k] * m.velocity_y[k] * m.velocity_y[k];
    const double fxy = mvxy_[k] - mass_[k] * m.velocity_x[k] * m.velocity_y[k];
    m.kinetic_xx[k] = fxx * norm;
    m.kinetic_yy[k] = fyy * norm;
    m.kinetic_xy[k] = fxy * norm;
    m.temperature[k] = 0.5 * (fxx + fyy) / count_[k];  // 2D: T = <m |v-u|^2> / 2 per grain
  }
  return m;
}

std::vector<std::pair<const char*, const std::vector<double>*>> FieldMaps::named() const {
  return {{"number_density", &number_density},   {"area_fraction", &area_fraction},
          {"velocity_x", &velocity_x},           {"velocity_y", &velocity_y},
          {"temperature", &temperature},         {"kinetic_pressure_xx", &kinetic_xx},
          {"kinetic_pressure_yy", &kinetic_yy},  {"kinetic_pressure_xy", &kinetic_xy},
          {"contact_pressure_xx", &contact_xx},  {"contact_pressure_xy", &contact_xy},
          {"contact_pressure_yx", &contact_yx},  {"contact_pressure_yy", &contact_yy}};
}

void FieldObserver::write(const std::string& first_dir) const {
  if (samples_ == 0) throw InputError("fields: no sample in the window");
  const FieldMaps m = maps();
  const fs::path out_dir = fs::path(first_dir) / "fields";
  fs::create_directories(out_dir);
  const std::string stem = "fields_" + std::to_string(o_.from) + "_" + std::to_string(o_.to);
  const std::string h5 = (out_dir / (stem + ".h5")).string();
  const auto datasets = m.named();
  const hsize_t n = static_cast<hsize_t>(side_);
  write_file_atomically(h5, [&](const std::string& tmp) {
    H5OutputFile file(tmp, h5);
    for (const auto& [name, values] : datasets)  // [iy][ix]
      write_h5_dataset(file.id(), name, H5T_NATIVE_DOUBLE, values->data(), {n, n}, h5);
    file.close();
  });

  // XDMF companion: a 2D co-rectilinear mesh of cell-centred attributes, for ParaView.
  std::ostringstream x;
  x << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n  <Grid Name=\"fields\" GridType=\"Uniform\">\n"
    << "   <Topology TopologyType=\"2DCoRectMesh\" Dimensions=\"" << side_ + 1 << " " << side_ + 1 << "\"/>\n"
    << "   <Geometry GeometryType=\"ORIGIN_DXDY\">\n"
    << "    <DataItem Dimensions=\"2\" Format=\"XML\">" << -o_.half_width << " " << -o_.half_width << "</DataItem>\n"
    << "    <DataItem Dimensions=\"2\" Format=\"XML\">" << o_.bin << " " << o_.bin << "</DataItem>\n   </Geometry>\n";
  for (const auto& [name, values] : datasets)
    x << "   <Attribute Name=\"" << name << "\" Center=\"Cell\">\n    <DataItem Dimensions=\"" << side_ << " " << side_
      << "\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << stem << ".h5:/" << name
      << "</DataItem>\n   </Attribute>\n";
  x << "  </Grid>\n </Domain>\n</Xdmf>\n";
  write_file_atomically(out_dir / (stem + ".xmf"), x.str());

  nlohmann::ordered_json j;
  j["window"] = {o_.from, o_.to};
  j["samples"] = samples_;
  j["every"] = o_.every;
  j["bin"] = o_.bin;
  j["half_width"] = o_.half_width;
  j["method"] = "binning by body centre; tracer frame; pressure tensors positive in compression; each contact's "
                "virial split along its branch vectors (r_i - c) and (c - r_j), each to its body's bin, tracer and "
                "wall contacts included (a wall contact's whole virial to its body's bin)";
  j["runs"] = runs_;
  j["tracer_diameter"] = tracer_diameter_;
  j["tracer_speed_at_end"] = speed_sum_ / static_cast<double>(runs_.size());
  j["replayed_from"] = sources_;
  const std::string json = (out_dir / (stem + ".json")).string();
  write_file_atomically(json, j.dump(2) + "\n");
  draw_plot("plot_fields.py", {h5, json, (out_dir / (stem + ".png")).string()});
  std::printf("fields over steps %ld..%ld (%ld samples) written to %s.*\n", o_.from, o_.to, samples_,
              (out_dir / stem).c_str());
}

int fields_command(const std::vector<std::string>& dirs, const FieldOptions& options) {
  FieldObserver fields(options);
  replay_pass(dirs, options.from, options.to, options.threads, {&fields});
  fields.write(dirs.front());
  return 0;
}

}  // namespace dragsim
