// Trajectories for other tools (trajectory_export.hpp): one replay pass feeds one writer.
#include "tools/src/trajectory_export.hpp"

#include <fcntl.h>
#include <hdf5.h>
#include <unistd.h>

#include <charconv>
#include <cmath>
#include <concepts>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/source_version.hpp"
#include "engine/simulation.hpp"
#include "replay/h5_dataset.hpp"
#include "replay/progress_line.hpp"
#include "tools/src/gsd_file.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

std::vector<std::uint32_t> body_types(const Simulation& sim) {
  const Bodies& b = sim.bodies();
  const std::size_t first = sim.has_tracer() ? 1 : 0;
  double smallest = INFINITY;
  for (std::size_t i = first; i < b.size(); ++i) smallest = std::min(smallest, b.radius[i]);
  std::vector<std::uint32_t> types(b.size(), 0);
  for (std::size_t i = first; i < b.size(); ++i) types[i] = b.radius[i] > smallest ? 1 : 0;
  if (sim.has_tracer()) types[0] = 2;
  return types;
}

// Where the frames go; frame(sim, k) is called for k = 0, 1, ... in step order.
class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual void frame(const Simulation& sim, std::size_t k) = 0;
  virtual void close() = 0;  // everything written; throws RunFailure if it cannot be
};

// ---- GSD, HOOMD schema 1.4 --------------------------------------------------------------
// Frame 0 holds everything; later frames hold only what changes (step, position, velocity,
// image, spin), and readers (gsd.hoomd, OVITO) take the rest from frame 0, as the schema says.
// Types and sizes follow the schema where readers check them (OVITO refuses any other type
// for the step, dimensions, box and N): configuration/step uint64, dimensions uint8 (2),
// box float32 [lx, ly, 1, 0, 0, 0] (Lz = 1: HOOMD's convention for 2D; a box side that float32
// cannot hold is rounded there, positions are not), particles/N uint32, types int8, typeid
// uint32, image int32 N x 3. Per-body reals are float64, not the schema's float32: gsd 2.7
// returns chunks in the type stored, and OVITO and freud read float64 too, so the replayed
// doubles survive. (HOOMD-blue itself, to start a run from the file, expects the schema's
// float32; not tried here.) Spin goes to log/particles/omega (HOOMD's angmom is a quaternion).
//
// Positions: dragsim's box is [0, lx) x [0, ly) (x periodic and wrapped into it; y between
// walls at 0 and ly, or periodic), HOOMD's is centred, [-L/2, L/2). So GSD's position is
// (x - lx/2, y - ly/2, 0), one binary64 subtraction each: exact for x >= lx/4 (Sterbenz),
// and otherwise the correctly rounded difference, which anyone can recompute from the
// replayed x (the test does), and which stays inside [-lx/2, lx/2).
constexpr std::uint32_t kHoomdSchema = (1u << 16) | 4u;

class GsdSink final : public FrameSink {
 public:
  GsdSink(const std::string& path, const std::string& name)
      : gsd_(path, name, std::string("dragsim ") + source_version(), "hoomd", kHoomdSchema) {}

  void frame(const Simulation& sim, std::size_t k) override {
    const Bodies& b = sim.bodies();
    const std::uint64_t n = b.size();
    const double half_x = 0.5 * sim.model().box_x, half_y = 0.5 * sim.model().box_y;
    const std::uint64_t step = static_cast<std::uint64_t>(sim.step_count());
    gsd_.write_chunk("configuration/step", 1, 1, &step);
    if (k == 0) {
      const std::uint8_t dimensions = 2;
      const float box[6] = {static_cast<float>(sim.model().box_x), static_cast<float>(sim.model().box_y), 1.0f,
                            0.0f, 0.0f, 0.0f};
      const std::uint32_t count = static_cast<std::uint32_t>(n);
      gsd_.write_chunk("configuration/dimensions", 1, 1, &dimensions);
      gsd_.write_chunk("configuration/box", 6, 1, box);
      gsd_.write_chunk("particles/N", 1, 1, &count);
      constexpr std::uint32_t width = 8;  // the longest name and its NUL, padded
      std::vector<std::int8_t> names(3 * width, 0);
      for (std::size_t t = 0; t < 3; ++t)
        for (std::size_t c = 0; kBodyTypeNames[t][c]; ++c) names[t * width + c] = kBodyTypeNames[t][c];
      gsd_.write_chunk("particles/types", 3, width, names.data());
      const std::vector<std::uint32_t> types = body_types(sim);
      gsd_.write_chunk("particles/typeid", n, 1, types.data());
      std::vector<double> diameter(n);
      for (std::size_t i = 0; i < n; ++i) diameter[i] = 2.0 * b.radius[i];
      gsd_.write_chunk("particles/diameter", n, 1, diameter.data());
      gsd_.write_chunk("particles/mass", n, 1, b.mass.data());
    }
    std::vector<double> position(3 * n), velocity(3 * n);
    std::vector<std::int32_t> image(3 * n, 0);
    for (std::size_t i = 0; i < n; ++i) {
      position[3 * i] = b.x[i] - half_x;
      position[3 * i + 1] = b.y[i] - half_y;
      position[3 * i + 2] = 0.0;
      velocity[3 * i] = b.vx[i];
      velocity[3 * i + 1] = b.vy[i];
      velocity[3 * i + 2] = 0.0;
      image[3 * i] = b.image_x[i];
      image[3 * i + 1] = b.image_y[i];
    }
    gsd_.write_chunk("particles/position", n, 3, position.data());
    gsd_.write_chunk("particles/velocity", n, 3, velocity.data());
    gsd_.write_chunk("particles/image", n, 3, image.data());
    gsd_.write_chunk("log/particles/omega", n, 1, b.omega.data());
    gsd_.end_frame();
  }
  void close() override { gsd_.close(); }

 private:
  GsdWriter gsd_;
};

// ---- H5MD 1.1 ---------------------------------------------------------------------------
// One particle group, particles/trajectory (MDAnalysis reads the first group, and builds a
// topology without a topology file only from that name). Bodies keep dragsim's coordinates
// [0, lx) x [0, ly) and their doubles; vectors are 3D with z = 0 and the box is 3D with a
// z edge of 1, because MDAnalysis refuses any box dimension but 3 (its boundary in z is
// "none"). The edges are a time-dependent 3 x 3 matrix, the form MDAnalysis unpacks.
// Reduced units carry no unit attribute (H5MD's way for numbers without a unit), so
// MDAnalysis must open it with convert_units=False. Time-independent data (species: the
// body types; mass; diameter) are plain datasets; step and time are stored once, under
// position, and hard-linked into the other elements (H5MD allows sharing them).
class H5Handle {
 public:
  H5Handle(hid_t id, herr_t (*close)(hid_t), const std::string& what) : id_(id), close_(close) {
    if (id_ < 0) throw RunFailure(what);
  }
  ~H5Handle() {
    if (id_ >= 0) close_(id_);
  }
  H5Handle(const H5Handle&) = delete;
  H5Handle& operator=(const H5Handle&) = delete;
  operator hid_t() const { return id_; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

class H5MdSink final : public FrameSink {
 public:
  H5MdSink(const std::string& path, const std::string& name, std::size_t frames, const std::string& dir)
      : file_(path, name), name_(name), frames_(frames), dir_(dir) {}

  void frame(const Simulation& sim, std::size_t k) override {
    const Bodies& b = sim.bodies();
    if (k == 0) create(sim);
    steps_.push_back(sim.step_count());
    times_.push_back(sim.time());
    std::vector<double> position(3 * n_, 0.0), velocity(3 * n_, 0.0);
    std::vector<std::int32_t> image(3 * n_, 0);
    for (std::size_t i = 0; i < n_; ++i) {
      position[3 * i] = b.x[i];
      position[3 * i + 1] = b.y[i];
      velocity[3 * i] = b.vx[i];
      velocity[3 * i + 1] = b.vy[i];
      image[3 * i] = b.image_x[i];
      image[3 * i + 1] = b.image_y[i];
    }
    write_frame("position/value", H5T_NATIVE_DOUBLE, k, position.data());
    write_frame("velocity/value", H5T_NATIVE_DOUBLE, k, velocity.data());
    write_frame("image/value", H5T_NATIVE_INT32, k, image.data());
  }

  void close() override {
    if (steps_.size() != frames_) throw std::logic_error("H5MD: not every frame was written");
    write_whole("position/step", H5T_NATIVE_INT64, steps_.data());
    write_whole("position/time", H5T_NATIVE_DOUBLE, times_.data());
    std::vector<double> edges(9 * frames_, 0.0);
    for (std::size_t k = 0; k < frames_; ++k) {
      edges[9 * k] = lx_;
      edges[9 * k + 4] = ly_;
      edges[9 * k + 8] = 1.0;
    }
    write_whole("box/edges/value", H5T_NATIVE_DOUBLE, edges.data());
    file_.close();
  }

 private:
  static constexpr const char* kGroup = "/particles/trajectory/";

  void create(const Simulation& sim) {
    const Bodies& b = sim.bodies();
    n_ = b.size();
    lx_ = sim.model().box_x;
    ly_ = sim.model().box_y;
    const hsize_t f = frames_, n = n_;
    {
      H5Handle h5md = group(file_.id(), "h5md");
      int_attribute(h5md, "version", {1, 1});
      H5Handle author = group(h5md, "author");
      string_attribute(author, "name", {"not recorded (written by dragsim export)"});
      H5Handle creator = group(h5md, "creator");
      string_attribute(creator, "name", {"dragsim"});
      string_attribute(creator, "version", {source_version()});
    }
    H5Handle particles = group(file_.id(), "particles");
    H5Handle traj = group(particles, "trajectory");
    H5Handle box = group(traj, "box");
    int_attribute(box, "dimension", {3}, true);
    string_attribute(box, "boundary", {"periodic", sim.model().has_walls() ? "none" : "periodic", "none"});
    H5Handle edges = group(box, "edges");
    for (const char* element : {"position", "velocity", "image"}) {
      H5Handle g = group(traj, element);
      dataset(g, "value", std::string(element) == "image" ? H5T_STD_I32LE : H5T_IEEE_F64LE, {f, n, 3});
    }
    dataset(edges, "value", H5T_IEEE_F64LE, {f, 3, 3});
    {
      H5Handle position = open_group("position");
      dataset(position, "step", H5T_STD_I64LE, {f});
      dataset(position, "time", H5T_IEEE_F64LE, {f});
    }
    for (const char* element : {"velocity", "image", "box/edges"})
      for (const char* link : {"step", "time"}) {
        const std::string from = std::string(kGroup) + "position/" + link;
        const std::string to = std::string(kGroup) + element + "/" + link;
        if (H5Lcreate_hard(file_.id(), from.c_str(), file_.id(), to.c_str(), H5P_DEFAULT, H5P_DEFAULT) < 0)
          throw RunFailure("cannot link " + to + " in " + name_);
      }
    const std::vector<std::uint32_t> types = body_types(sim);
    std::vector<std::int32_t> species(types.begin(), types.end());
    std::vector<double> diameter(n_);
    for (std::size_t i = 0; i < n_; ++i) diameter[i] = 2.0 * b.radius[i];
    const std::string g = kGroup;
    write_h5_dataset(file_.id(), (g + "species").c_str(), H5T_NATIVE_INT32, species.data(), {n}, name_);
    write_h5_dataset(file_.id(), (g + "mass").c_str(), H5T_NATIVE_DOUBLE, b.mass.data(), {n}, name_);
    write_h5_dataset(file_.id(), (g + "diameter").c_str(), H5T_NATIVE_DOUBLE, diameter.data(), {n}, name_);
    // What the numbers mean, for a reader without this file's documentation.
    H5Handle parameters = group(file_.id(), "parameters");
    H5Handle ours = group(parameters, "dragsim");
    string_attribute(ours, "run_directory", {dir_});
    string_attribute(ours, "species_names", {kBodyTypeNames[0], kBodyTypeNames[1], kBodyTypeNames[2]});
    string_attribute(ours, "units", {"reduced: small-grain diameter d = 1, mass m = 1, k_n = 1; time in tau"});
    string_attribute(ours, "coordinates", {"x in [0, lx) periodic; y in [0, ly) between walls or periodic; z = 0"});
  }

  H5Handle group(hid_t parent, const char* name) {
    H5Handle gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose, "cannot create a group property list");
    H5Pset_obj_track_times(gcpl, false);  // no times in the file: the same export, the same bytes
    return H5Handle(H5Gcreate2(parent, name, H5P_DEFAULT, gcpl, H5P_DEFAULT), H5Gclose,
                    std::string("cannot create group ") + name + " in " + name_);
  }
  H5Handle open_group(const std::string& element) {
    return H5Handle(H5Gopen2(file_.id(), (kGroup + element).c_str(), H5P_DEFAULT), H5Gclose,
                    "cannot open " + element + " in " + name_);
  }
  void dataset(hid_t parent, const char* name, hid_t type, std::vector<hsize_t> dims) {
    H5Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose,
                   "cannot create a dataspace");
    H5Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "cannot create a dataset property list");
    H5Pset_obj_track_times(dcpl, false);
    H5Handle set(H5Dcreate2(parent, name, type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose,
                 std::string("cannot create dataset ") + name + " in " + name_);
  }
  void int_attribute(hid_t object, const char* name, std::vector<std::int32_t> values, bool scalar = false) {
    const hsize_t count = values.size();
    H5Handle space(scalar ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &count, nullptr), H5Sclose,
                   "cannot create a dataspace");
    H5Handle attr(H5Acreate2(object, name, H5T_STD_I32LE, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
                  std::string("cannot create attribute ") + name + " in " + name_);
    if (H5Awrite(attr, H5T_NATIVE_INT32, values.data()) < 0)
      throw RunFailure(std::string("cannot write attribute ") + name + " in " + name_);
  }
  // Fixed-length NUL-terminated strings; one string is a scalar attribute, several an array.
  void string_attribute(hid_t object, const char* name, const std::vector<std::string>& values) {
    std::size_t width = 1;
    for (const std::string& v : values) width = std::max(width, v.size() + 1);
    std::string packed(width * values.size(), '\0');
    for (std::size_t i = 0; i < values.size(); ++i) packed.replace(i * width, values[i].size(), values[i]);
    H5Handle type(H5Tcopy(H5T_C_S1), H5Tclose, "cannot create a string type");
    H5Tset_size(type, width);
    H5Tset_strpad(type, H5T_STR_NULLTERM);
    const hsize_t count = values.size();
    H5Handle space(values.size() == 1 ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &count, nullptr), H5Sclose,
                   "cannot create a dataspace");
    H5Handle attr(H5Acreate2(object, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
                  std::string("cannot create attribute ") + name + " in " + name_);
    if (H5Awrite(attr, type, packed.data()) < 0)
      throw RunFailure(std::string("cannot write attribute ") + name + " in " + name_);
  }
  // Frame k of a (frames, N, 3) dataset.
  void write_frame(const std::string& element, hid_t mem_type, std::size_t k, const void* data) {
    H5Handle set(H5Dopen2(file_.id(), (kGroup + element).c_str(), H5P_DEFAULT), H5Dclose,
                 "cannot open " + element + " in " + name_);
    H5Handle space(H5Dget_space(set), H5Sclose, "cannot read the shape of " + element);
    const hsize_t start[3] = {k, 0, 0}, count[3] = {1, n_, 3};
    H5Sselect_hyperslab(space, H5S_SELECT_SET, start, nullptr, count, nullptr);
    H5Handle memory(H5Screate_simple(3, count, nullptr), H5Sclose, "cannot create a dataspace");
    if (H5Dwrite(set, mem_type, memory, space, H5P_DEFAULT, data) < 0)
      throw RunFailure("cannot write frame " + std::to_string(k) + " of " + element + " in " + name_);
  }
  void write_whole(const std::string& element, hid_t mem_type, const void* data) {
    H5Handle set(H5Dopen2(file_.id(), (kGroup + element).c_str(), H5P_DEFAULT), H5Dclose,
                 "cannot open " + element + " in " + name_);
    if (H5Dwrite(set, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
      throw RunFailure("cannot write " + element + " in " + name_);
  }

  H5OutputFile file_;
  std::string name_;
  std::size_t frames_, n_ = 0;
  std::string dir_;
  double lx_ = 0.0, ly_ = 0.0;
  std::vector<std::int64_t> steps_;
  std::vector<double> times_;
};

// ---- ParaView series --------------------------------------------------------------------
// OUT.pvd (a VTK Collection) lists, for each frame, STEM/bodies_<step>.vtp (a vertex per body
// with radius, type, velocity and spin) and STEM/chains_<step>.vtp (a line per touching pair,
// from the first body's centre to the second's nearest periodic image, so lines never cross
// the box; |f_n|, f_n and f_t as cell data), STEM being OUT without .pvd, beside it. XML
// polydata, ASCII (doubles round-trip: Text below). The frames are written into STEM.tmp/,
// which replaces STEM/ when all are there; OUT.pvd is written last.
const std::regex kFrameFile("(bodies|chains)_[0-9]{12}\\.vtp");

std::string step_name(const char* what, long step) {
  char name[48];
  std::snprintf(name, sizeof name, "%s_%012ld.vtp", what, step);
  return name;
}

// The ASCII arrays' text: doubles in the shortest form that reads back to the same bits
// (std::to_chars; ParaView 5.11 and Python's float() read them so), integers as they are.
struct Text {
  std::string s;
  Text& operator<<(const char* t) {
    s += t;
    return *this;
  }
  Text& operator<<(double v) {
    char buf[32];
    s.append(buf, std::to_chars(buf, buf + sizeof buf, v).ptr);
    return *this;
  }
  template <std::integral I>
  Text& operator<<(I v) {
    char buf[24];
    s.append(buf, std::to_chars(buf, buf + sizeof buf, v).ptr);
    return *this;
  }
};

void vtp_begin(Text& o, std::size_t points, std::size_t verts, std::size_t lines) {
  o << "<?xml version=\"1.0\"?>\n"
    << "<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>\n<Piece NumberOfPoints=\""
    << points << "\" NumberOfVerts=\"" << verts << "\" NumberOfLines=\"" << lines
    << "\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n";
}
template <class F>
void vtp_array(Text& o, const char* type, const char* name, int components, std::size_t count, F value) {
  o << "<DataArray type=\"" << type << "\" Name=\"" << name << "\" NumberOfComponents=\"" << components
    << "\" format=\"ascii\">\n";
  for (std::size_t i = 0; i < count; ++i) {
    value(i);
    o << "\n";
  }
  o << "</DataArray>\n";
}
void vtp_end(Text& o) { o << "</Piece>\n</PolyData>\n</VTKFile>\n"; }

std::string bodies_vtp(const Simulation& sim) {
  const Bodies& b = sim.bodies();
  const std::size_t n = b.size();
  const std::vector<std::uint32_t> types = body_types(sim);
  Text o;
  vtp_begin(o, n, n, 0);
  o << "<PointData Scalars=\"radius\" Vectors=\"velocity\">\n";
  vtp_array(o, "Float64", "radius", 1, n, [&](std::size_t i) { o << b.radius[i]; });
  vtp_array(o, "Int32", "type", 1, n, [&](std::size_t i) { o << types[i]; });
  vtp_array(o, "Float64", "velocity", 3, n, [&](std::size_t i) { o << b.vx[i] << " " << b.vy[i] << " 0"; });
  vtp_array(o, "Float64", "omega", 1, n, [&](std::size_t i) { o << b.omega[i]; });
  o << "</PointData>\n<Points>\n";
  vtp_array(o, "Float64", "Points", 3, n, [&](std::size_t i) { o << b.x[i] << " " << b.y[i] << " 0"; });
  o << "</Points>\n<Verts>\n";
  vtp_array(o, "Int64", "connectivity", 1, n, [&](std::size_t i) { o << i; });
  vtp_array(o, "Int64", "offsets", 1, n, [&](std::size_t i) { o << i + 1; });
  o << "</Verts>\n";
  vtp_end(o);
  return o.s;
}

std::string chains_vtp(const Simulation& sim) {
  const Bodies& b = sim.bodies();
  std::vector<ChainContact> chain;
  sim.force_chain(chain);
  const std::size_t m = chain.size();
  Text o;
  vtp_begin(o, 2 * m, 0, m);
  o << "<CellData Scalars=\"abs_normal_force\">\n";
  vtp_array(o, "Float64", "abs_normal_force", 1, m, [&](std::size_t k) { o << std::fabs(chain[k].normal_force); });
  vtp_array(o, "Float64", "normal_force", 1, m, [&](std::size_t k) { o << chain[k].normal_force; });
  vtp_array(o, "Float64", "tangential_force", 1, m, [&](std::size_t k) { o << chain[k].tangential_force; });
  vtp_array(o, "Int64", "first", 1, m, [&](std::size_t k) { o << chain[k].first; });
  vtp_array(o, "Int64", "second", 1, m, [&](std::size_t k) { o << chain[k].second; });
  o << "</CellData>\n<Points>\n";
  vtp_array(o, "Float64", "Points", 3, 2 * m, [&](std::size_t p) {
    const ChainContact& c = chain[p / 2];
    double dx = 0.0, dy = 0.0;
    if (p % 2) sim.separation(c.second, c.first, dx, dy);
    o << b.x[c.first] + dx << " " << b.y[c.first] + dy << " 0";
  });
  o << "</Points>\n<Lines>\n";
  vtp_array(o, "Int64", "connectivity", 1, 2 * m, [&](std::size_t p) { o << p; });
  vtp_array(o, "Int64", "offsets", 1, m, [&](std::size_t k) { o << 2 * (k + 1); });
  o << "</Lines>\n";
  vtp_end(o);
  return o.s;
}

std::string xml_escaped(const std::string& text) {
  std::string out;
  for (char c : text)
    out += c == '&' ? "&amp;" : c == '<' ? "&lt;" : c == '>' ? "&gt;" : c == '"' ? "&quot;" : std::string(1, c);
  return out;
}

struct SeriesPaths {
  fs::path pvd, frames, pending, retired;  // OUT.pvd, STEM/, STEM.tmp/, STEM.old.tmp/
  std::string folder;                       // STEM's name, as the .pvd names its files
};
SeriesPaths series_paths(const std::string& out) {
  const fs::path pvd(out);
  const fs::path parent = pvd.has_parent_path() ? pvd.parent_path() : fs::path(".");
  const std::string stem = pvd.stem().string();
  return {pvd, parent / stem, parent / (stem + ".tmp"), parent / (stem + ".old.tmp"), stem};
}

class PvdSeries final : public FrameSink {
 public:
  explicit PvdSeries(const std::string& out) : p_(series_paths(out)) {
    fs::remove_all(p_.pending);  // left by an export that was killed
    fs::create_directory(p_.pending);
  }
  // The frames are plain writes into the pending folder, which nobody reads until it is
  // renamed; close() makes them all durable at once first (an fsync per file cost 10 ms each).
  void frame(const Simulation& sim, std::size_t) override {
    const long step = sim.step_count();
    write_plain(p_.pending / step_name("bodies", step), bodies_vtp(sim));
    write_plain(p_.pending / step_name("chains", step), chains_vtp(sim));
    frames_.push_back({step, sim.time()});
  }
  void close() override {
    std::ostringstream xml;
    xml << std::setprecision(17) << "<?xml version=\"1.0\"?>\n"
        << "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n<Collection>\n";
    for (const auto& [step, time] : frames_)
      for (const auto& [part, what] : {std::pair{0, "bodies"}, {1, "chains"}})
        xml << "<DataSet timestep=\"" << time << "\" part=\"" << part << "\" name=\"" << what << "\" file=\""
            << xml_escaped(p_.folder) << "/" << step_name(what, step) << "\"/>\n";
    xml << "</Collection>\n</VTKFile>\n";
    // Every frame file and the folder on disk (one syncfs for the filesystem that holds
    // them), then the new frames take STEM's name in one rename; the old go after the .pvd.
    {
      const int folder = ::open(p_.pending.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
      const bool synced = folder >= 0 && ::syncfs(folder) == 0 && ::fsync(folder) == 0;
      if (folder >= 0) ::close(folder);
      if (!synced) throw RunFailure("cannot make the frames in " + p_.pending.string() + " durable");
    }
    fs::remove_all(p_.retired);
    if (fs::exists(p_.frames)) fs::rename(p_.frames, p_.retired);
    fs::rename(p_.pending, p_.frames);
    write_file_atomically(p_.pvd, xml.str());
    fs::remove_all(p_.retired);
  }
  static void write_plain(const fs::path& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    out.close();
    if (!out) throw RunFailure("cannot write " + path.string() + " (disk full or not writable?)");
  }
  void abandon() noexcept {
    std::error_code ignored;
    fs::remove_all(p_.pending, ignored);
  }

 private:
  SeriesPaths p_;
  std::vector<std::pair<long, double>> frames_;
};

// ---- the pass ---------------------------------------------------------------------------
// Feeds every sampled step to the sink, with a progress line on stderr.
class TrajectoryObserver final : public Observer {
 public:
  TrajectoryObserver(const SampleSteps& steps, FrameSink& sink, std::size_t frames)
      : steps_(steps), sink_(sink), progress_("export: frames", static_cast<long>(frames)) {}
  long next_step(long now) const override { return steps_.next(now); }
  void observe(const std::string&, const Simulation& sim) override {
    sink_.frame(sim, written_++);
    progress_.update(static_cast<long>(written_), "step " + std::to_string(sim.step_count()));
  }
  void end_run(const std::string&) override { progress_.finish(); }
  std::size_t written() const { return written_; }

 private:
  SampleSteps steps_;
  FrameSink& sink_;
  ProgressLine progress_;
  std::size_t written_ = 0;
};

// Can `out` be written (its folder exists and is writable; for .pvd, the frames folder and
// the temporary ones beside it are absent or an earlier export's)? InputError if not.
void check_trajectory_output(const std::string& out, TrajectoryFormat format) {
  const fs::path parent = fs::path(out).has_parent_path() ? fs::path(out).parent_path() : fs::path(".");
  if (!fs::is_directory(parent)) throw InputError("cannot write " + out + ": " + parent.string() + " is not a directory");
  if (::access(parent.c_str(), W_OK | X_OK) != 0)
    throw InputError("cannot write " + out + ": the folder " + parent.string() + " is not writable");
  if (fs::is_directory(out)) throw InputError("cannot write " + out + ": it is a folder");
  if (format != TrajectoryFormat::pvd) return;
  // Only an earlier series (or what a killed export left) is replaced or removed: never a
  // folder of someone else's files.
  const SeriesPaths p = series_paths(out);
  for (const fs::path& folder : {p.frames, p.pending, p.retired}) {
    if (!fs::exists(folder)) continue;
    if (!fs::is_directory(folder))
      throw InputError("cannot write " + out + ": " + folder.string() + ", which the series needs, is a file");
    for (const auto& entry : fs::directory_iterator(folder)) {
      const std::string name = entry.path().filename().string();
      if (!std::regex_match(name, kFrameFile))
        throw InputError("cannot write " + out + ": its frames folder " + folder.string() + " holds " + name +
                         ", which no export wrote; move it or choose another name");
    }
  }
}

}  // namespace

void export_trajectory(const std::string& dir, const SampleSteps& window, const std::string& out,
                       TrajectoryFormat format) {
  check_trajectory_output(out, format);  // before the replay, which may be long
  const std::size_t frames = static_cast<std::size_t>((window.to - window.from) / window.every) + 1;
  auto pass = [&](FrameSink& sink) {
    TrajectoryObserver observer(window, sink, frames);
    replay_pass({dir}, window.from, window.to, 1, {&observer});
    if (observer.written() != frames) throw std::logic_error("export: the pass sampled fewer frames than the window has");
    sink.close();
  };
  if (format == TrajectoryFormat::pvd) {
    PvdSeries series(out);
    try {
      pass(series);
    } catch (...) {
      series.abandon();
      throw;
    }
  } else {
    write_file_atomically(out, [&](const std::string& tmp) {
      if (format == TrajectoryFormat::gsd) {
        GsdSink sink(tmp, out);
        pass(sink);
      } else {
        H5MdSink sink(tmp, out, frames, dir);
        pass(sink);
      }
    });
  }
  std::printf("exported steps %ld to %ld every %ld of %s (%zu frames) to %s\n", window.from, window.to, window.every,
              dir.c_str(), frames, out.c_str());
}

}  // namespace dragsim
