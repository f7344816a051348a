// Checkpoint files (see checkpoint.hpp): the engine state, bit for bit, in HDF5 behind a
// checksummed user block. It must never leave a partial file at the target path, never
// hand bytes to libhdf5 before their checksum is verified, never let libhdf5 print to the
// terminal, and never touch a running simulation. libhdf5 here is the serial, non-thread-
// safe build: call these functions from one thread at a time.
//
// Layout, format version 1
// ------------------------
// Bytes [0, 512): the HDF5 user block, holding our header (all integers little-endian):
//     0  char[16]  magic "DRAGSIM-CKPT\0" and three zero bytes
//    16  u32       format version (1)
//    20  u32       user block size (512)
//    24  u64       file length in bytes (detects truncation)
//    32  u64       XXH64 (seed 0) of bytes [512, length)
//    40  u64       XXH64 (seed 0) of bytes [0, 512) with this field read as zero
//    48  zeros up to 512 (covered by the header checksum, so any flipped byte is caught)
// Bytes [512, length): an ordinary HDF5 file (base address 512; h5dump/h5py open it):
//   /  attributes   format_version u32, step i64 (EngineState.step), meta_step i64
//                   (CheckpointMeta.step), state_digest u64, has_tracer u8,
//                   tracer_contact_x f64, tracer_contact_y f64, events_offset u64
//   /scenario_toml, /fingerprint, /provenance
//                   scalar fixed-length strings, UTF-8, size = length + 1 (NUL-terminated;
//                   the reader keeps exactly size - 1 bytes, so any text round-trips)
//   /bodies/        x y vx vy omega fx fy torque radius mass inv_mass inertia  f64[n]
//                   image_x image_y  i32[n]
//   /walls/         spring_bottom spring_top  f64[n]
//   /springs/       first second u32[m], xi f64[m]  (non-zero springs, canonical order)
//   /external/      body u32[k], fx fy f64[k]
// Every 1-D dataset is stored little-endian; non-empty ones are chunked (at most 65536
// elements a chunk) with shuffle + zstd (filter 32015, level 3); empty ones are contiguous
// with zero length. Object timestamps are off, so one state gives one sequence of bytes.
//
// Writing: libhdf5 builds the file in memory (core driver); envelope.cpp fills the header
// and writes path.tmp, fsyncs it, renames it over path and fsyncs the folder. Reading:
// envelope.cpp checks magic, version, length and both checksums; only then does libhdf5
// open the file, and every length is checked against /bodies/x before it is used.
#include "checkpoint/checkpoint.hpp"

#include <hdf5.h>
#include <zstd.h>

#include <mutex>
#include <new>
#include <vector>

#include "checkpoint/zstd_filter.h"

namespace dragsim {

// The bytes around the HDF5 part: header, checksums and the crash-safe commit
// (envelope.cpp). Internal to this library, so declared here rather than in a header.
namespace envelope {
constexpr std::size_t kUserBlock = 512;  // seal() checks that the HDF5 superblock follows it
void seal(std::vector<unsigned char>& image);  // fills bytes [0, 512): magic, length, checksums
// Writes path.tmp, fsyncs, renames over path, fsyncs the folder; removes path.tmp on failure.
std::uint64_t write_durably(const std::string& path, const std::vector<unsigned char>& image);
// The file's bytes, after every check passed; throws CheckpointError on any mismatch.
std::vector<unsigned char> load_verified(const std::string& path);
}  // namespace envelope

namespace {

using envelope::kUserBlock;

constexpr std::uint32_t kFormatVersion = 1;
constexpr hsize_t kChunkElements = 65536;
constexpr unsigned kZstdLevel = DRAGSIM_ZSTD_DEFAULT_LEVEL;
constexpr hsize_t kMaxElements = hsize_t{1} << 31;      // far above any real scene
constexpr std::size_t kMaxStringBytes = std::size_t{1} << 26;

// ---- libhdf5 wrappers: ids close themselves; errors become CheckpointError text.
herr_t collect_error(unsigned, const H5E_error2_t* e, void* out) {
  auto& messages = *static_cast<std::vector<std::string>*>(out);
  messages.emplace_back(e->desc ? e->desc : "");
  if (e->func_name) messages.back() += std::string(" (in ") + e->func_name + ")";
  return 0;
}

// "what: <the outermost HDF5 error>: <the innermost one, which holds errno texts>".
[[noreturn]] void fail_h5(const std::string& what) {
  std::vector<std::string> messages;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, collect_error, &messages);
  H5Eclear2(H5E_DEFAULT);
  std::string text = what;
  if (!messages.empty()) text += ": " + messages.front();
  if (messages.size() > 1) text += ": " + messages.back();
  throw CheckpointError(text);
}

class H5Id {
 public:
  H5Id(hid_t id, herr_t (*close)(hid_t), const std::string& what) : id_(id), close_(close) {
    if (id_ < 0) fail_h5(what);
  }
  H5Id(const H5Id&) = delete;
  H5Id& operator=(const H5Id&) = delete;
  ~H5Id() {
    if (id_ >= 0) close_(id_);
  }
  operator hid_t() const { return id_; }
  // Closes now, so that errors while flushing are reported rather than ignored.
  void close(const std::string& what) {
    const hid_t id = id_;
    id_ = -1;
    if (close_(id) < 0) fail_h5(what);
  }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

void check(herr_t status, const std::string& what) {
  if (status < 0) fail_h5(what);
}

// Once per process: our filter, and no HDF5 error stacks printed to stderr.
void init_hdf5() {
  static std::once_flag once;
  std::call_once(once, [] {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    if (H5Zregister(dragsim_zstd_filter_class()) < 0) fail_h5("cannot register the zstd filter");
  });
}

template <class T> struct Types;
template <> struct Types<double> {
  static hid_t file() { return H5T_IEEE_F64LE; }
  static hid_t mem() { return H5T_NATIVE_DOUBLE; }
  static constexpr H5T_class_t cls = H5T_FLOAT;
};
template <> struct Types<std::int32_t> {
  static hid_t file() { return H5T_STD_I32LE; }
  static hid_t mem() { return H5T_NATIVE_INT32; }
  static constexpr H5T_class_t cls = H5T_INTEGER;
};
template <> struct Types<std::uint32_t> {
  static hid_t file() { return H5T_STD_U32LE; }
  static hid_t mem() { return H5T_NATIVE_UINT32; }
  static constexpr H5T_class_t cls = H5T_INTEGER;
};

H5Id make_group(hid_t parent, const char* name) {
  H5Id gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose, "cannot create a group property list");
  check(H5Pset_obj_track_times(gcpl, 0), "cannot turn off group timestamps");
  return H5Id(H5Gcreate2(parent, name, H5P_DEFAULT, gcpl, H5P_DEFAULT), H5Gclose,
              std::string("cannot create group /") + name);
}

template <class T, class Allocator>
void write_array(hid_t group, const std::string& where, const char* name, const std::vector<T, Allocator>& v) {
  const std::string path = where + "/" + name;
  const hsize_t n = v.size();
  H5Id space(H5Screate_simple(1, &n, nullptr), H5Sclose, "cannot create the dataspace of " + path);
  H5Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "cannot create a dataset property list");
  check(H5Pset_obj_track_times(dcpl, 0), "cannot turn off timestamps of " + path);
  if (n > 0) {  // zero-length datasets cannot be chunked (and need no compression)
    const hsize_t chunk = std::min(n, kChunkElements);
    check(H5Pset_chunk(dcpl, 1, &chunk), "cannot set the chunk size of " + path);
    check(H5Pset_shuffle(dcpl), "cannot set the shuffle filter on " + path);
    check(H5Pset_filter(dcpl, DRAGSIM_ZSTD_FILTER_ID, H5Z_FLAG_MANDATORY, 1, &kZstdLevel),
          "cannot set the zstd filter on " + path);
  }
  H5Id ds(H5Dcreate2(group, name, Types<T>::file(), space, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose,
          "cannot create dataset " + path);
  if (n > 0) check(H5Dwrite(ds, Types<T>::mem(), H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), "cannot write " + path);
  ds.close("cannot write " + path);
}

// A dataset must be stored as write_array stores it before libhdf5 decodes it: chunked, with
// shuffle then zstd, every chunk through both filters (mask 0) and every chunk one zstd frame
// that says it holds a whole chunk. libhdf5 1.10 trusts all of this: a chunk read as if
// unfiltered, or a frame shorter than its chunk, makes it read past its buffers (found by
// tests/fuzz/fuzz_checkpoint_body.cpp on re-sealed files).
void check_storage(hid_t ds, const std::string& path, std::size_t element_size) {
  const auto refuse = [&](const std::string& why) {
    throw CheckpointError("dataset " + path + " is not stored as dragsim stores it: " + why);
  };
  H5Id dcpl(H5Dget_create_plist(ds), H5Pclose, "cannot read the storage of " + path);
  hsize_t chunk = 0;
  if (H5Pget_layout(dcpl) != H5D_CHUNKED) refuse("not chunked");
  if (H5Pget_chunk(dcpl, 1, &chunk) != 1 || chunk == 0 || chunk > kChunkElements) refuse("a bad chunk shape");
  const auto filter = [&](unsigned index) {
    unsigned flags = 0, config = 0, values[4] = {0, 0, 0, 0};
    std::size_t count = 4;  // in: room in `values`; out: how many the filter has
    return H5Pget_filter2(dcpl, index, &flags, &count, values, 0, nullptr, &config);
  };
  if (H5Pget_nfilters(dcpl) != 2 || filter(0) != H5Z_FILTER_SHUFFLE || filter(1) != DRAGSIM_ZSTD_FILTER_ID)
    refuse("its filters are not shuffle then zstd");
  const hsize_t chunk_bytes = chunk * element_size;
  H5Id space(H5Dget_space(ds), H5Sclose, "cannot read the shape of " + path);  // libhdf5 1.10 takes no H5S_ALL here
  hsize_t chunks = 0;
  if (H5Dget_num_chunks(ds, space, &chunks) < 0) refuse("its chunks cannot be listed");
  std::vector<unsigned char> frame;
  for (hsize_t k = 0; k < chunks; ++k) {
    hsize_t offset = 0, size = 0;
    unsigned mask = 0;
    haddr_t address = 0;
    if (H5Dget_chunk_info(ds, space, k, &offset, &mask, &address, &size) < 0) refuse("a chunk cannot be listed");
    if (mask != 0) refuse("a chunk skips a filter");
    // A zstd frame of a chunk is never much larger than the chunk itself.
    if (size == 0 || size > ZSTD_compressBound(chunk_bytes)) refuse("a chunk has an impossible size");
    frame.resize(size);
    std::uint32_t raw_mask = 0;
    if (H5Dread_chunk(ds, H5P_DEFAULT, &offset, &raw_mask, frame.data()) < 0) refuse("a chunk cannot be read");
    if (ZSTD_getFrameContentSize(frame.data(), frame.size()) != chunk_bytes)
      refuse("a chunk's zstd frame does not hold a whole chunk");
  }
}

template <class T, class Allocator = std::allocator<T>>
std::vector<T, Allocator> read_array(hid_t group, const std::string& where, const char* name) {
  const std::string path = where + "/" + name;
  H5Id ds(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose, "checkpoint has no dataset " + path);
  H5Id type(H5Dget_type(ds), H5Tclose, "cannot read the type of " + path);
  if (H5Tget_class(type) != Types<T>::cls || H5Tget_size(type) != sizeof(T))
    throw CheckpointError("dataset " + path + " has the wrong element type");
  H5Id space(H5Dget_space(ds), H5Sclose, "cannot read the shape of " + path);
  hsize_t n = 0;
  if (H5Sget_simple_extent_ndims(space) != 1 || H5Sget_simple_extent_dims(space, &n, nullptr) != 1)
    throw CheckpointError("dataset " + path + " is not one-dimensional");
  if (n > kMaxElements) throw CheckpointError("dataset " + path + " claims " + std::to_string(n) + " elements");
  if (n > 0) check_storage(ds, path, sizeof(T));
  std::vector<T, Allocator> v(n);
  if (n > 0) check(H5Dread(ds, Types<T>::mem(), H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), "cannot read " + path);
  return v;
}

void write_string(hid_t file, const char* name, const std::string& text) {
  H5Id type(H5Tcopy(H5T_C_S1), H5Tclose, "cannot create a string type");
  check(H5Tset_size(type, text.size() + 1), "cannot size the string /" + std::string(name));
  check(H5Tset_strpad(type, H5T_STR_NULLTERM), "cannot set string padding");
  check(H5Tset_cset(type, H5T_CSET_UTF8), "cannot set the string character set");
  H5Id space(H5Screate(H5S_SCALAR), H5Sclose, "cannot create a scalar dataspace");
  H5Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "cannot create a dataset property list");
  check(H5Pset_obj_track_times(dcpl, 0), "cannot turn off timestamps");
  H5Id ds(H5Dcreate2(file, name, type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose,
          "cannot create dataset /" + std::string(name));
  check(H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, text.c_str()), "cannot write /" + std::string(name));
  ds.close("cannot write /" + std::string(name));
}

std::string read_string(hid_t file, const char* name) {
  const std::string path = "/" + std::string(name);
  H5Id ds(H5Dopen2(file, name, H5P_DEFAULT), H5Dclose, "checkpoint has no dataset " + path);
  H5Id type(H5Dget_type(ds), H5Tclose, "cannot read the type of " + path);
  const std::size_t size = H5Tget_size(type);
  if (H5Tget_class(type) != H5T_STRING || H5Tis_variable_str(type) != 0 || size < 1 || size > kMaxStringBytes)
    throw CheckpointError("dataset " + path + " is not a fixed-length string");
  H5Id space(H5Dget_space(ds), H5Sclose, "cannot read the shape of " + path);
  if (H5Sget_simple_extent_npoints(space) != 1) throw CheckpointError("dataset " + path + " is not a scalar");
  std::string text(size, '\0');
  check(H5Dread(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, text.data()), "cannot read " + path);
  text.resize(size - 1);  // drop the terminating NUL only, keep every byte before it
  return text;
}

template <class T>
void write_attribute(hid_t object, const char* name, hid_t file_type, hid_t mem_type, T value) {
  H5Id space(H5Screate(H5S_SCALAR), H5Sclose, "cannot create a scalar dataspace");
  H5Id attr(H5Acreate2(object, name, file_type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
            std::string("cannot create attribute ") + name);
  check(H5Awrite(attr, mem_type, &value), std::string("cannot write attribute ") + name);
}

template <class T>
T read_attribute(hid_t object, const char* name, hid_t mem_type, H5T_class_t cls) {
  H5Id attr(H5Aopen(object, name, H5P_DEFAULT), H5Aclose, std::string("checkpoint has no attribute ") + name);
  H5Id type(H5Aget_type(attr), H5Tclose, std::string("cannot read the type of attribute ") + name);
  H5Id space(H5Aget_space(attr), H5Sclose, std::string("cannot read the shape of attribute ") + name);
  if (H5Tget_class(type) != cls || H5Tget_size(type) != sizeof(T) || H5Sget_simple_extent_npoints(space) != 1)
    throw CheckpointError(std::string("attribute ") + name + " has the wrong type or shape");
  T value{};
  check(H5Aread(attr, mem_type, &value), std::string("cannot read attribute ") + name);
  return value;
}

// Builds the whole file in memory (core driver, no backing store) and returns its bytes.
// libhdf5 never touches the disk: a failed write there (a full disk) leaves an HDF5 file
// that cannot be closed and crashes the library at exit, so all file I/O is ours.
std::vector<unsigned char> build_image(const std::string& path, const EngineState& s, const CheckpointMeta& meta) {
  H5Id fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose, "cannot create a file property list");
  check(H5Pset_userblock(fcpl, kUserBlock), "cannot reserve the user block");
  check(H5Pset_obj_track_times(fcpl, 0), "cannot turn off root group timestamps");
  // Small B-tree nodes: the default ones (about 2 KiB per chunked dataset, 1 KiB per
  // group) would be a third of a 1000-grain file. Our datasets have few chunks each.
  check(H5Pset_istore_k(fcpl, 2), "cannot set the chunk index node size");
  check(H5Pset_sym_k(fcpl, 4, 4), "cannot set the group node size");
  H5Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "cannot create a file access property list");
  check(H5Pset_fapl_core(fapl, 1 << 20, 0), "cannot select the in-memory file driver");
  H5Id file(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, fcpl, fapl), H5Fclose, "cannot create the in-memory file");

  write_attribute<std::uint32_t>(file, "format_version", H5T_STD_U32LE, H5T_NATIVE_UINT32, kFormatVersion);
  write_attribute<std::int64_t>(file, "step", H5T_STD_I64LE, H5T_NATIVE_INT64, s.step);
  write_attribute<std::int64_t>(file, "meta_step", H5T_STD_I64LE, H5T_NATIVE_INT64, meta.step);
  write_attribute<std::uint64_t>(file, "state_digest", H5T_STD_U64LE, H5T_NATIVE_UINT64, meta.state_digest);
  write_attribute<std::uint8_t>(file, "has_tracer", H5T_STD_U8LE, H5T_NATIVE_UINT8, meta.has_tracer ? 1 : 0);
  write_attribute<double>(file, "tracer_contact_x", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, s.tracer_contact_x);
  write_attribute<double>(file, "tracer_contact_y", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, s.tracer_contact_y);
  write_attribute<std::uint64_t>(file, "events_offset", H5T_STD_U64LE, H5T_NATIVE_UINT64, meta.events_offset);
  write_string(file, "scenario_toml", meta.scenario_toml);
  write_string(file, "fingerprint", meta.fingerprint);
  write_string(file, "provenance", meta.provenance);

  const Bodies& b = s.bodies;
  {
    H5Id g = make_group(file, "bodies");
    for (auto [name, v] : {std::pair{"x", &b.x}, {"y", &b.y}, {"vx", &b.vx}, {"vy", &b.vy}, {"omega", &b.omega},
                           {"fx", &b.fx}, {"fy", &b.fy}, {"torque", &b.torque}, {"radius", &b.radius},
                           {"mass", &b.mass}, {"inv_mass", &b.inv_mass}, {"inertia", &b.inertia}})
      write_array(g, "/bodies", name, *v);
    write_array(g, "/bodies", "image_x", b.image_x);
    write_array(g, "/bodies", "image_y", b.image_y);
  }
  {
    H5Id g = make_group(file, "walls");
    write_array(g, "/walls", "spring_bottom", s.wall_spring_bottom);
    write_array(g, "/walls", "spring_top", s.wall_spring_top);
  }
  {
    std::vector<std::uint32_t> first, second;
    std::vector<double> xi;
    for (const TangentialSpring& t : s.springs) {
      first.push_back(t.first);
      second.push_back(t.second);
      xi.push_back(t.xi);
    }
    H5Id g = make_group(file, "springs");
    write_array(g, "/springs", "first", first);
    write_array(g, "/springs", "second", second);
    write_array(g, "/springs", "xi", xi);
  }
  {
    std::vector<std::uint32_t> body;
    std::vector<double> fx, fy;
    for (const ExternalForce& e : s.external) {
      body.push_back(e.body);
      fx.push_back(e.fx);
      fy.push_back(e.fy);
    }
    H5Id g = make_group(file, "external");
    write_array(g, "/external", "body", body);
    write_array(g, "/external", "fx", fx);
    write_array(g, "/external", "fy", fy);
  }
  check(H5Fflush(file, H5F_SCOPE_GLOBAL), "cannot flush the in-memory file");
  const ssize_t size = H5Fget_file_image(file, nullptr, 0);
  if (size < 0) fail_h5("cannot size the file image");
  // The image starts at the superblock; the user block in front of it is ours to fill.
  std::vector<unsigned char> image(kUserBlock + static_cast<std::size_t>(size));
  if (H5Fget_file_image(file, image.data() + kUserBlock, static_cast<std::size_t>(size)) != size)
    fail_h5("cannot copy the file image");
  file.close("cannot close the in-memory file");
  return image;
}

// A state whose arrays disagree would make a file no reader accepts: refuse to write it.
void validate_state(const EngineState& s) {
  const Bodies& b = s.bodies;
  const std::size_t n = b.size();
  auto same = [n](std::size_t got, const char* name) {
    if (got != n)
      throw CheckpointError(std::string("the state's ") + name + " has " + std::to_string(got) +
                            " entries but bodies.x has " + std::to_string(n));
  };
  for (auto [name, v] : {std::pair{"bodies.y", &b.y}, {"bodies.vx", &b.vx}, {"bodies.vy", &b.vy},
                         {"bodies.omega", &b.omega}, {"bodies.fx", &b.fx}, {"bodies.fy", &b.fy},
                         {"bodies.torque", &b.torque}, {"bodies.radius", &b.radius}, {"bodies.mass", &b.mass},
                         {"bodies.inv_mass", &b.inv_mass}, {"bodies.inertia", &b.inertia},
                         {"wall_spring_bottom", &s.wall_spring_bottom}, {"wall_spring_top", &s.wall_spring_top}})
    same(v->size(), name);
  same(b.image_x.size(), "bodies.image_x");
  same(b.image_y.size(), "bodies.image_y");
  for (const TangentialSpring& t : s.springs)
    if (t.first >= n || t.second >= n) throw CheckpointError("the state has a spring on a missing body");
  for (const ExternalForce& e : s.external)
    if (e.body >= n) throw CheckpointError("the state has an external force on a missing body");
}

CheckpointMeta read_meta(hid_t file) {
  CheckpointMeta m;
  const auto version = read_attribute<std::uint32_t>(file, "format_version", H5T_NATIVE_UINT32, H5T_INTEGER);
  if (version != kFormatVersion)
    throw CheckpointError("checkpoint data has format version " + std::to_string(version));
  m.step = static_cast<long>(read_attribute<std::int64_t>(file, "meta_step", H5T_NATIVE_INT64, H5T_INTEGER));
  m.state_digest = read_attribute<std::uint64_t>(file, "state_digest", H5T_NATIVE_UINT64, H5T_INTEGER);
  m.has_tracer = read_attribute<std::uint8_t>(file, "has_tracer", H5T_NATIVE_UINT8, H5T_INTEGER) != 0;
  m.events_offset = read_attribute<std::uint64_t>(file, "events_offset", H5T_NATIVE_UINT64, H5T_INTEGER);
  m.scenario_toml = read_string(file, "scenario_toml");
  m.fingerprint = read_string(file, "fingerprint");
  m.provenance = read_string(file, "provenance");
  return m;
}

void expect_length(std::size_t got, std::size_t want, const std::string& path, const char* against) {
  if (got != want)
    throw CheckpointError("dataset " + path + " has " + std::to_string(got) + " elements but " + against + " has " +
                          std::to_string(want));
}

EngineState read_state(hid_t file) {
  EngineState s;
  s.step = static_cast<long>(read_attribute<std::int64_t>(file, "step", H5T_NATIVE_INT64, H5T_INTEGER));
  s.tracer_contact_x = read_attribute<double>(file, "tracer_contact_x", H5T_NATIVE_DOUBLE, H5T_FLOAT);
  s.tracer_contact_y = read_attribute<double>(file, "tracer_contact_y", H5T_NATIVE_DOUBLE, H5T_FLOAT);

  Bodies& b = s.bodies;
  {
    H5Id g(H5Gopen2(file, "bodies", H5P_DEFAULT), H5Gclose, "checkpoint has no group /bodies");
    b.x = read_array<double, PageAligned<double>>(g, "/bodies", "x");
    const std::size_t n = b.x.size();
    for (auto [name, v] : {std::pair{"y", &b.y}, {"vx", &b.vx}, {"vy", &b.vy}, {"omega", &b.omega}, {"fx", &b.fx},
                           {"fy", &b.fy}, {"torque", &b.torque}, {"radius", &b.radius}, {"mass", &b.mass},
                           {"inv_mass", &b.inv_mass}, {"inertia", &b.inertia}}) {
      *v = read_array<double, PageAligned<double>>(g, "/bodies", name);
      expect_length(v->size(), n, std::string("/bodies/") + name, "/bodies/x");
    }
    b.image_x = read_array<std::int32_t, PageAligned<std::int32_t>>(g, "/bodies", "image_x");
    expect_length(b.image_x.size(), n, "/bodies/image_x", "/bodies/x");
    b.image_y = read_array<std::int32_t, PageAligned<std::int32_t>>(g, "/bodies", "image_y");
    expect_length(b.image_y.size(), n, "/bodies/image_y", "/bodies/x");
  }
  const std::size_t n = b.size();
  {
    H5Id g(H5Gopen2(file, "walls", H5P_DEFAULT), H5Gclose, "checkpoint has no group /walls");
    s.wall_spring_bottom = read_array<double, PageAligned<double>>(g, "/walls", "spring_bottom");
    expect_length(s.wall_spring_bottom.size(), n, "/walls/spring_bottom", "/bodies/x");
    s.wall_spring_top = read_array<double, PageAligned<double>>(g, "/walls", "spring_top");
    expect_length(s.wall_spring_top.size(), n, "/walls/spring_top", "/bodies/x");
  }
  {
    H5Id g(H5Gopen2(file, "springs", H5P_DEFAULT), H5Gclose, "checkpoint has no group /springs");
    const auto first = read_array<std::uint32_t>(g, "/springs", "first");
    const auto second = read_array<std::uint32_t>(g, "/springs", "second");
    const auto xi = read_array<double>(g, "/springs", "xi");
    expect_length(second.size(), first.size(), "/springs/second", "/springs/first");
    expect_length(xi.size(), first.size(), "/springs/xi", "/springs/first");
    s.springs.reserve(first.size());
    for (std::size_t k = 0; k < first.size(); ++k) {
      if (first[k] >= n || second[k] >= n)
        throw CheckpointError("/springs entry " + std::to_string(k) + " names a body beyond the " +
                              std::to_string(n) + " in /bodies");
      s.springs.push_back({first[k], second[k], xi[k]});
    }
  }
  {
    H5Id g(H5Gopen2(file, "external", H5P_DEFAULT), H5Gclose, "checkpoint has no group /external");
    const auto body = read_array<std::uint32_t>(g, "/external", "body");
    const auto fx = read_array<double>(g, "/external", "fx");
    const auto fy = read_array<double>(g, "/external", "fy");
    expect_length(fx.size(), body.size(), "/external/fx", "/external/body");
    expect_length(fy.size(), body.size(), "/external/fy", "/external/body");
    for (std::size_t k = 0; k < body.size(); ++k) {
      if (body[k] >= n)
        throw CheckpointError("/external/body[" + std::to_string(k) + "] = " + std::to_string(body[k]) +
                              " is not one of the " + std::to_string(n) + " bodies");
      s.external.push_back({body[k], fx[k], fy[k]});
    }
  }
  return s;
}

// Verifies, opens and hands the file to `read`; every failure becomes CheckpointError.
template <class Result, class Read>
Result read_verified(const std::string& path, Read read) {
  init_hdf5();
  const std::vector<unsigned char> bytes = envelope::load_verified(path);
  try {
    // libhdf5 opens the verified bytes from memory (core driver), never the file again.
    H5Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "cannot create a file access property list");
    check(H5Pset_fapl_core(fapl, 1 << 16, 0), "cannot select the in-memory driver");
    check(H5Pset_file_image(fapl, const_cast<unsigned char*>(bytes.data()), bytes.size()),
          "cannot hand the checkpoint image to libhdf5");
    // The core driver refuses a name that exists on disk when it is given an image: the
    // name is only a label here.
    const std::string label = path + " (verified image in memory)";
    H5Id file(H5Fopen(label.c_str(), H5F_ACC_RDONLY, fapl), H5Fclose, "libhdf5 cannot open checkpoint " + path);
    return read(static_cast<hid_t>(file));
  } catch (const CheckpointError& e) {
    throw CheckpointError("checkpoint " + path + ": " + e.what());
  } catch (const std::bad_alloc&) {
    throw CheckpointError("checkpoint " + path + ": out of memory while reading (damaged sizes?)");
  }
}

}  // namespace

// The fingerprint names everything that decides whether this build reproduces a file's
// trajectory bitwise: format, byte order, type sizes, compiler and value-changing flags.
std::string build_fingerprint() {
  std::string f = "dragsim-ckpt v" + std::to_string(kFormatVersion);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  f += "; little-endian";
#else
  f += "; big-endian";
#endif
  f += "; double " + std::to_string(sizeof(double)) + "; long " + std::to_string(sizeof(long));
#if defined(__clang__)
  f += std::string("; clang ") + __clang_version__;
#elif defined(__GNUC__)
  f += "; gcc " + std::to_string(__GNUC__) + "." + std::to_string(__GNUC_MINOR__) + "." +
       std::to_string(__GNUC_PATCHLEVEL__);
#else
  f += "; unknown compiler";
#endif
#ifdef DRAGSIM_CXX_FLAGS
  f += std::string("; flags ") + DRAGSIM_CXX_FLAGS;
#endif
#if defined(__FAST_MATH__)
  f += "; fast-math";
#endif
#if defined(__FLT_EVAL_METHOD__)
  f += "; flt-eval " + std::to_string(__FLT_EVAL_METHOD__);
#endif
#if defined(__SSE2_MATH__)
  f += "; sse2";
#elif defined(__aarch64__)
  f += "; aarch64";
#endif
#if defined(__FMA__)
  f += "; fma-isa";  // FMA instructions available (contraction is still off by flag)
#endif
  while (!f.empty() && f.back() == ' ') f.pop_back();
  // The state digest's function is part of what a file's digests mean: XXH64 over the
  // layout in README "Checking a digest by hand" since 2026-12-15 (files before have none).
  f += "; state-digest xxh64";
  return f;
}

namespace {

// The compiler flags that can change a double's value: contraction, the fast-math family,
// the target ISA and FPU mode, excess precision and rounding. Optimisation levels, debug
// information, defines and the like do not (the g++ -O2 and -O3 builds agreed on the CI
// scenes' digests, PITFALLS.md; an audit's digests decide in any case).
bool changes_values(const std::string& flag) {
  static const char* const prefixes[] = {"-ffp-contract", "-ffast-math", "-fno-fast-math", "-m", "-fexcess-precision",
                                         "-frounding-math", "-funsafe-math", "-ffinite-math", "-fassociative-math",
                                         "-freciprocal-math", "-fno-signed-zeros", "-fno-trapping-math", "-fcx-"};
  for (const char* p : prefixes)
    if (flag.rfind(p, 0) == 0) return true;
  return false;
}

}  // namespace

std::string arithmetic_contract(const std::string& fingerprint) {
  // The fields are "; "-separated; the compiler's name and version, and the flags that do
  // not change values, do not fix the bits.
  std::string contract, field;
  std::size_t at = 0;
  while (at <= fingerprint.size()) {
    const std::size_t end = std::min(fingerprint.find("; ", at), fingerprint.size());
    field = fingerprint.substr(at, end - at);
    at = end + 2;
    if (field.rfind("gcc ", 0) == 0 || field.rfind("clang ", 0) == 0 || field == "unknown compiler") continue;
    if (field.rfind("flags ", 0) == 0) {
      std::string kept = "flags";
      std::size_t p = 6;
      while (p < field.size()) {
        const std::size_t q = std::min(field.find(' ', p), field.size());
        const std::string flag = field.substr(p, q - p);
        if (changes_values(flag)) kept += " " + flag;
        p = q + 1;
      }
      field = kept;
    }
    contract += (contract.empty() ? "" : "; ") + field;
  }
  return contract;
}

bool predates_xxh64_digest(const std::string& fingerprint) {
  return fingerprint.find("; state-digest ") == std::string::npos;
}

void register_zstd_filter() { init_hdf5(); }

std::uint64_t write_checkpoint(const std::string& path, const EngineState& state, const CheckpointMeta& meta) {
  init_hdf5();
  try {
    validate_state(state);
    std::vector<unsigned char> image = build_image(path, state, meta);
    envelope::seal(image);
    return envelope::write_durably(path, image);
  } catch (const CheckpointError& e) {
    throw CheckpointError("cannot write checkpoint " + path + ": " + e.what());
  } catch (const std::bad_alloc&) {
    throw CheckpointError("cannot write checkpoint " + path + ": out of memory");
  }
}

Checkpoint read_checkpoint(const std::string& path) {
  return read_verified<Checkpoint>(path, [](hid_t file) {
    Checkpoint c;
    c.meta = read_meta(file);
    c.state = read_state(file);
    return c;
  });
}

CheckpointMeta read_checkpoint_meta(const std::string& path) {
  return read_verified<CheckpointMeta>(path, [](hid_t file) { return read_meta(file); });
}

std::uint64_t raw_state_bytes(const EngineState& s) {
  const Bodies& b = s.bodies;
  std::uint64_t bytes = 0;
  for (const auto* v : {&b.x, &b.y, &b.vx, &b.vy, &b.omega, &b.fx, &b.fy, &b.torque, &b.radius, &b.mass,
                        &b.inv_mass, &b.inertia, &s.wall_spring_bottom, &s.wall_spring_top})
    bytes += v->size() * sizeof(double);
  bytes += (b.image_x.size() + b.image_y.size()) * sizeof(std::int32_t);
  bytes += s.springs.size() * (2 * sizeof(std::uint32_t) + sizeof(double));
  bytes += s.external.size() * (sizeof(std::uint32_t) + 2 * sizeof(double));
  return bytes;
}

}  // namespace dragsim
