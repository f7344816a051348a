// A writer of GSD files (General Simulation Data, the format of HOOMD-blue, read by gsd,
// OVITO, freud and MDAnalysis), file layer 2.0 as gsd 2.x writes it, without libgsd (Debian
// has none). The layout, from gsd's own gsd.c/gsd.h:
//   header (256 bytes)  magic 0x65DF65DF65DF65DF, index_location, index_allocated_entries,
//                       namelist_location, namelist_allocated_entries (uint64 each),
//                       schema_version, gsd_version (uint32; version = major << 16 | minor),
//                       application[64], schema[64], reserved[80] (NUL padded)
//   chunks              the raw data, N x M elements of one type each, anywhere after it
//   index               one 32-byte entry a chunk: frame, N (uint64), location (int64),
//                       M (uint32), name id (uint16), type (uint8), flags (uint8, 0), sorted
//                       by (frame, id) over the whole file (gsd 2 finds chunks by bisection);
//                       unused entries are zero (location 0 ends the list)
//   namelist            the chunk names, each NUL-terminated, packed, in id order, then an
//                       empty name; allocated in whole 64-byte entries, the last byte 0
// All little-endian. This writer streams the chunks, then writes the index and the namelist at
// the end and the header last, so memory holds only the index, never a frame.
#pragma once
#include <cstdint>
#include <fstream>
#include <map>
#include <string>
#include <vector>

namespace dragsim {

class GsdWriter {
 public:
  // Creates (truncates) `path`; `name` is how messages call it (the final path, when `path`
  // is a temporary one). `schema_version` as major << 16 | minor.
  GsdWriter(const std::string& path, const std::string& name, const std::string& application,
            const std::string& schema, std::uint32_t schema_version);

  // One chunk of the frame under way: N rows of M elements of T (row-major).
  template <class T>
  void write_chunk(const std::string& chunk, std::uint64_t n, std::uint32_t m, const T* data);
  // The frame under way is complete; the next chunks belong to the next frame.
  void end_frame();
  std::uint64_t frames() const { return frame_; }
  // Writes the index, the namelist and the header and closes the file, checking the close;
  // throws RunFailure naming the file.
  void close();

 private:
  struct Entry {
    std::uint64_t frame, n;
    std::int64_t location;
    std::uint32_t m;
    std::uint16_t id;
    std::uint8_t type;
  };
  void write_raw(const std::string& chunk, std::uint64_t n, std::uint32_t m, std::uint8_t type, std::size_t size,
                 const void* data);
  void check(const char* what);

  std::ofstream out_;
  std::string name_, application_, schema_;
  std::uint32_t schema_version_;
  std::uint64_t frame_ = 0, offset_ = 0;
  std::vector<Entry> index_, frame_entries_;
  std::map<std::string, std::uint16_t> ids_;
  std::vector<std::string> names_;  // by id
};

// gsd's element type codes (enum gsd_type).
template <class T> constexpr std::uint8_t gsd_type_code() = delete;
template <> constexpr std::uint8_t gsd_type_code<std::uint8_t>() { return 1; }
template <> constexpr std::uint8_t gsd_type_code<std::uint32_t>() { return 3; }
template <> constexpr std::uint8_t gsd_type_code<std::uint64_t>() { return 4; }
template <> constexpr std::uint8_t gsd_type_code<std::int8_t>() { return 5; }
template <> constexpr std::uint8_t gsd_type_code<std::int32_t>() { return 7; }
template <> constexpr std::uint8_t gsd_type_code<float>() { return 9; }
template <> constexpr std::uint8_t gsd_type_code<double>() { return 10; }

template <class T>
void GsdWriter::write_chunk(const std::string& chunk, std::uint64_t n, std::uint32_t m, const T* data) {
  write_raw(chunk, n, m, gsd_type_code<T>(), sizeof(T) * n * m, data);
}

}  // namespace dragsim
