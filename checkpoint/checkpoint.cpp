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
#include "checkpoint/checkpoint.hpp"

#include <fcntl.h>
#include <hdf5.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <new>
#include <vector>

#include "checkpoint/zstd_filter.h"

namespace dragsim {
namespace {

constexpr char kMagic[16] = "DRAGSIM-CKPT";  // 12 letters, then NUL padding to 16
constexpr std::size_t kMagicLength = 13;     // the letters and the first NUL
constexpr std::uint32_t kFormatVersion = 1;
constexpr std::size_t kUserBlock = 512;
constexpr std::size_t kChecksumOffset = 32, kHeaderChecksumOffset = 40;
constexpr hsize_t kChunkElements = 65536;
constexpr unsigned kZstdLevel = DRAGSIM_ZSTD_DEFAULT_LEVEL;
constexpr hsize_t kMaxElements = hsize_t{1} << 31;      // far above any real scene
constexpr std::size_t kMaxStringBytes = std::size_t{1} << 26;

// ---- XXH64 (Yann Collet's xxHash, 64-bit), streaming; libzstd does not export its copy.
class Xxh64 {
 public:
  void update(const unsigned char* p, std::size_t n) {
    total_ += n;
    if (fill_ + n < 32) {
      std::memcpy(buffer_ + fill_, p, n);
      fill_ += n;
      return;
    }
    if (fill_ > 0) {
      const std::size_t take = 32 - fill_;
      std::memcpy(buffer_ + fill_, p, take);
      consume_stripe(buffer_);
      p += take;
      n -= take;
      fill_ = 0;
    }
    for (; n >= 32; p += 32, n -= 32) consume_stripe(p);
    std::memcpy(buffer_, p, n);
    fill_ = n;
  }

  std::uint64_t digest() const {
    std::uint64_t h;
    if (total_ >= 32) {
      h = rotl(v_[0], 1) + rotl(v_[1], 7) + rotl(v_[2], 12) + rotl(v_[3], 18);
      for (std::uint64_t v : v_) h = (h ^ round(0, v)) * P1 + P4;
    } else {
      h = P5;  // seed 0
    }
    h += total_;
    const unsigned char* p = buffer_;
    std::size_t n = fill_;
    for (; n >= 8; p += 8, n -= 8) h = rotl(h ^ round(0, load64(p)), 27) * P1 + P4;
    if (n >= 4) {
      h = rotl(h ^ (std::uint64_t{load32(p)} * P1), 23) * P2 + P3;
      p += 4;
      n -= 4;
    }
    for (; n > 0; ++p, --n) h = rotl(h ^ (*p * P5), 11) * P1;
    h ^= h >> 33;
    h *= P2;
    h ^= h >> 29;
    h *= P3;
    h ^= h >> 32;
    return h;
  }

 private:
  static constexpr std::uint64_t P1 = 11400714785074694791ULL, P2 = 14029467366897019727ULL,
                                 P3 = 1609587929392839161ULL, P4 = 9650029242287828579ULL,
                                 P5 = 2870177450012600261ULL;
  static std::uint64_t rotl(std::uint64_t x, int r) { return (x << r) | (x >> (64 - r)); }
  static std::uint64_t round(std::uint64_t acc, std::uint64_t in) { return rotl(acc + in * P2, 31) * P1; }
  static std::uint32_t load32(const unsigned char* p) {
    return std::uint32_t{p[0]} | std::uint32_t{p[1]} << 8 | std::uint32_t{p[2]} << 16 | std::uint32_t{p[3]} << 24;
  }
  static std::uint64_t load64(const unsigned char* p) { return load32(p) | std::uint64_t{load32(p + 4)} << 32; }
  void consume_stripe(const unsigned char* p) {
    for (int k = 0; k < 4; ++k) v_[k] = round(v_[k], load64(p + 8 * k));
  }

  std::uint64_t v_[4] = {P1 + P2, P2, 0, 0 - P1};
  unsigned char buffer_[32] = {};
  std::size_t fill_ = 0;
  std::uint64_t total_ = 0;
};

void put_le(unsigned char* p, std::uint64_t v, int bytes) {
  for (int k = 0; k < bytes; ++k) p[k] = static_cast<unsigned char>(v >> (8 * k));
}
std::uint64_t get_le(const unsigned char* p, int bytes) {
  std::uint64_t v = 0;
  for (int k = 0; k < bytes; ++k) v |= std::uint64_t{p[k]} << (8 * k);
  return v;
}

// ---- POSIX helpers: every failure names the path and strerror(errno).
[[noreturn]] void fail_errno(const std::string& what, const std::string& path) {
  throw CheckpointError(what + " " + path + ": " + std::strerror(errno));
}

struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

// Reads exactly n bytes at offset; false on a short read (the file changed under us).
bool read_at(int fd, unsigned char* p, std::size_t n, off_t offset) {
  while (n > 0) {
    const ssize_t got = ::pread(fd, p, n, offset);
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) return false;
    p += got;
    n -= static_cast<std::size_t>(got);
    offset += got;
  }
  return true;
}

// XXH64 of bytes [from, to) of an open file.
std::uint64_t hash_range(int fd, off_t from, off_t to, const std::string& path) {
  Xxh64 h;
  std::vector<unsigned char> buf(1 << 20);
  for (off_t at = from; at < to;) {
    const std::size_t n = static_cast<std::size_t>(std::min<off_t>(to - at, static_cast<off_t>(buf.size())));
    if (!read_at(fd, buf.data(), n, at)) fail_errno("cannot read checkpoint", path);
    h.update(buf.data(), n);
    at += static_cast<off_t>(n);
  }
  return h.digest();
}

std::uint64_t header_checksum(std::array<unsigned char, kUserBlock> header) {
  std::memset(header.data() + kHeaderChecksumOffset, 0, 8);
  Xxh64 h;
  h.update(header.data(), header.size());
  return h.digest();
}

// Checks magic, version, length and both checksums, without libhdf5. Throws on mismatch.
void verify_file(const std::string& path) {
  Fd f;
  f.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (f.fd < 0) fail_errno("cannot open checkpoint", path);
  struct stat st;
  if (::fstat(f.fd, &st) != 0) fail_errno("cannot stat checkpoint", path);
  const auto size = static_cast<std::uint64_t>(st.st_size);
  if (size == 0) throw CheckpointError("checkpoint " + path + " is empty (truncated, or not a dragsim checkpoint)");

  std::array<unsigned char, kUserBlock> header{};
  const std::size_t have = static_cast<std::size_t>(std::min<std::uint64_t>(size, kUserBlock));
  if (!read_at(f.fd, header.data(), have, 0)) fail_errno("cannot read checkpoint", path);
  if (std::memcmp(header.data(), kMagic, std::min(have, kMagicLength)) != 0)
    throw CheckpointError(path + " is not a dragsim checkpoint (no DRAGSIM-CKPT magic)");
  if (size < kUserBlock)
    throw CheckpointError("checkpoint " + path + " is truncated: " + std::to_string(size) +
                          " bytes, shorter than its 512-byte header");
  if (std::memcmp(header.data(), kMagic, sizeof kMagic) != 0 ||
      get_le(header.data() + kHeaderChecksumOffset, 8) != header_checksum(header))
    throw CheckpointError("checkpoint " + path + " has a damaged header (header checksum mismatch)");
  const auto version = static_cast<std::uint32_t>(get_le(header.data() + 16, 4));
  if (version != kFormatVersion)
    throw CheckpointError("checkpoint " + path + " has format version " + std::to_string(version) +
                          "; this build reads version " + std::to_string(kFormatVersion));
  if (get_le(header.data() + 20, 4) != kUserBlock)
    throw CheckpointError("checkpoint " + path + " has a damaged header (user block size)");
  const std::uint64_t length = get_le(header.data() + 24, 8);
  if (size < length)
    throw CheckpointError("checkpoint " + path + " is truncated: " + std::to_string(size) + " of " +
                          std::to_string(length) + " bytes");
  if (size > length)
    throw CheckpointError("checkpoint " + path + " has " + std::to_string(size) + " bytes but its header says " +
                          std::to_string(length) + ": trailing data, the file is damaged");
  if (hash_range(f.fd, kUserBlock, static_cast<off_t>(length), path) != get_le(header.data() + kChecksumOffset, 8))
    throw CheckpointError("checkpoint " + path + ": checksum mismatch, the file is damaged");
}

// Writes the header into the user block of a closed HDF5 file and fsyncs it.
void seal_file(const std::string& tmp) {
  Fd f;
  f.fd = ::open(tmp.c_str(), O_RDWR | O_CLOEXEC);
  if (f.fd < 0) fail_errno("cannot reopen temporary checkpoint", tmp);
  struct stat st;
  if (::fstat(f.fd, &st) != 0) fail_errno("cannot stat temporary checkpoint", tmp);
  const auto length = static_cast<std::uint64_t>(st.st_size);
  if (length < kUserBlock) throw CheckpointError("temporary checkpoint " + tmp + " is shorter than its user block");

  std::array<unsigned char, kUserBlock> header{};
  std::memcpy(header.data(), kMagic, sizeof kMagic);
  put_le(header.data() + 16, kFormatVersion, 4);
  put_le(header.data() + 20, kUserBlock, 4);
  put_le(header.data() + 24, length, 8);
  put_le(header.data() + kChecksumOffset, hash_range(f.fd, kUserBlock, static_cast<off_t>(length), tmp), 8);
  put_le(header.data() + kHeaderChecksumOffset, header_checksum(header), 8);
  for (std::size_t done = 0; done < kUserBlock;) {
    const ssize_t n = ::pwrite(f.fd, header.data() + done, kUserBlock - done, static_cast<off_t>(done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail_errno("cannot write checkpoint header to", tmp);
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(f.fd) != 0) fail_errno("cannot fsync", tmp);
  const int fd = f.fd;
  f.fd = -1;
  if (::close(fd) != 0) fail_errno("cannot close", tmp);  // NFS reports write errors here
}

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

template <class T>
void write_array(hid_t group, const std::string& where, const char* name, const std::vector<T>& v) {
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

template <class T>
std::vector<T> read_array(hid_t group, const std::string& where, const char* name) {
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
  std::vector<T> v(n);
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

void write_hdf5(const std::string& tmp, const EngineState& s, const CheckpointMeta& meta) {
  H5Id fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose, "cannot create a file property list");
  check(H5Pset_userblock(fcpl, kUserBlock), "cannot reserve the user block");
  check(H5Pset_obj_track_times(fcpl, 0), "cannot turn off root group timestamps");
  H5Id file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, fcpl, H5P_DEFAULT), H5Fclose, "cannot create " + tmp);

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
  file.close("cannot finish writing " + tmp);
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
    b.x = read_array<double>(g, "/bodies", "x");
    const std::size_t n = b.x.size();
    for (auto [name, v] : {std::pair{"y", &b.y}, {"vx", &b.vx}, {"vy", &b.vy}, {"omega", &b.omega}, {"fx", &b.fx},
                           {"fy", &b.fy}, {"torque", &b.torque}, {"radius", &b.radius}, {"mass", &b.mass},
                           {"inv_mass", &b.inv_mass}, {"inertia", &b.inertia}}) {
      *v = read_array<double>(g, "/bodies", name);
      expect_length(v->size(), n, std::string("/bodies/") + name, "/bodies/x");
    }
    b.image_x = read_array<std::int32_t>(g, "/bodies", "image_x");
    expect_length(b.image_x.size(), n, "/bodies/image_x", "/bodies/x");
    b.image_y = read_array<std::int32_t>(g, "/bodies", "image_y");
    expect_length(b.image_y.size(), n, "/bodies/image_y", "/bodies/x");
  }
  const std::size_t n = b.size();
  {
    H5Id g(H5Gopen2(file, "walls", H5P_DEFAULT), H5Gclose, "checkpoint has no group /walls");
    s.wall_spring_bottom = read_array<double>(g, "/walls", "spring_bottom");
    expect_length(s.wall_spring_bottom.size(), n, "/walls/spring_bottom", "/bodies/x");
    s.wall_spring_top = read_array<double>(g, "/walls", "spring_top");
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
  verify_file(path);
  try {
    H5Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "cannot create a file access property list");
    H5Id file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, fapl), H5Fclose, "libhdf5 cannot open checkpoint " + path);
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
  return f;
}

void register_zstd_filter() { init_hdf5(); }

std::uint64_t write_checkpoint(const std::string& path, const EngineState& state, const CheckpointMeta& meta) {
  init_hdf5();
  const std::string tmp = path + ".tmp";
  // Removes the temporary file on every way out but success.
  struct TmpGuard {
    const std::string& tmp;
    bool keep = false;
    ~TmpGuard() {
      if (!keep) ::unlink(tmp.c_str());
    }
  } guard{tmp};

  try {
    validate_state(state);
    {  // Create it ourselves first: a missing folder or a read-only disk gets errno text.
      Fd f;
      f.fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
      if (f.fd < 0) fail_errno("cannot create checkpoint", tmp);
    }
    write_hdf5(tmp, state, meta);
    seal_file(tmp);
    struct stat st;
    if (::stat(tmp.c_str(), &st) != 0) fail_errno("cannot stat", tmp);
    if (::rename(tmp.c_str(), path.c_str()) != 0) fail_errno("cannot rename " + tmp + " to", path);
    guard.keep = true;  // the name is gone; nothing left to remove

    // The rename is durable only once the folder is on disk too.
    std::string dir = std::filesystem::path(path).parent_path().string();
    if (dir.empty()) dir = ".";
    Fd d;
    d.fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (d.fd < 0 || ::fsync(d.fd) != 0) fail_errno("cannot fsync the folder of", path);
    return static_cast<std::uint64_t>(st.st_size);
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

bool is_checkpoint_file(const std::string& path) {
  Fd f;
  f.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  unsigned char head[sizeof kMagic];
  return f.fd >= 0 && read_at(f.fd, head, sizeof head, 0) && std::memcmp(head, kMagic, sizeof kMagic) == 0;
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
