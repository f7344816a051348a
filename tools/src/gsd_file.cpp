// The GSD file layer 2.0 (gsd_file.hpp).
#include "tools/src/gsd_file.hpp"

#include <algorithm>
#include <bit>
#include <cstring>
#include <stdexcept>

#include "checkpoint/errors.hpp"

namespace dragsim {

// The file is little-endian; the structs below are written as the host lays them out.
static_assert(std::endian::native == std::endian::little, "the GSD writer assumes a little-endian host");

namespace {

constexpr std::uint64_t kMagic = 0x65DF65DF65DF65DFull;
constexpr std::uint32_t kFileLayer = 2u << 16;  // 2.0
constexpr std::size_t kNameEntry = 64;          // the namelist is allocated in these

#pragma pack(push, 1)
struct Header {
  std::uint64_t magic, index_location, index_allocated_entries, namelist_location, namelist_allocated_entries;
  std::uint32_t schema_version, gsd_version;
  char application[64], schema[64], reserved[80];
};
struct IndexEntry {
  std::uint64_t frame, n;
  std::int64_t location;
  std::uint32_t m;
  std::uint16_t id;
  std::uint8_t type, flags;
};
#pragma pack(pop)
static_assert(sizeof(Header) == 256 && sizeof(IndexEntry) == 32, "GSD's on-disk sizes");

void copy_name(char (&field)[64], const std::string& text) {
  std::memset(field, 0, sizeof field);
  std::memcpy(field, text.data(), std::min(text.size(), sizeof field - 1));
}

}  // namespace

GsdWriter::GsdWriter(const std::string& path, const std::string& name, const std::string& application,
                     const std::string& schema, std::uint32_t schema_version)
    : out_(path, std::ios::binary | std::ios::trunc), name_(name), application_(application), schema_(schema),
      schema_version_(schema_version) {
  if (!out_) throw RunFailure("cannot create " + name_);
  // A zero header for now (magic 0: not yet a GSD file); close() writes the real one last.
  const Header blank{};
  out_.write(reinterpret_cast<const char*>(&blank), sizeof blank);
  offset_ = sizeof blank;
  check("write");
}

void GsdWriter::write_raw(const std::string& chunk, std::uint64_t n, std::uint32_t m, std::uint8_t type,
                          std::size_t size, const void* data) {
  if (n == 0 || m == 0) throw std::logic_error("GSD chunk " + chunk + " is empty (gsd reads such chunks as corrupt)");
  auto found = ids_.find(chunk);
  if (found == ids_.end()) {
    if (names_.size() == UINT16_MAX) throw std::logic_error("GSD namelist full");
    found = ids_.emplace(chunk, static_cast<std::uint16_t>(names_.size())).first;
    names_.push_back(chunk);
  }
  for (const Entry& e : frame_entries_)
    if (e.id == found->second) throw std::logic_error("GSD chunk " + chunk + " written twice in one frame");
  frame_entries_.push_back({frame_, n, static_cast<std::int64_t>(offset_), m, found->second, type});
  out_.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
  offset_ += size;
  check("write");
}

void GsdWriter::end_frame() {
  // gsd 2 bisects the whole index by (frame, id).
  std::sort(frame_entries_.begin(), frame_entries_.end(), [](const Entry& a, const Entry& b) { return a.id < b.id; });
  index_.insert(index_.end(), frame_entries_.begin(), frame_entries_.end());
  frame_entries_.clear();
  ++frame_;
}

void GsdWriter::close() {
  if (!frame_entries_.empty()) end_frame();
  // The index: every entry, then zeros. gsd checks each entry's frame against the allocated
  // count, which is at least the number of entries, so at least the number of frames.
  Header h{};
  h.magic = kMagic;
  h.gsd_version = kFileLayer;
  h.schema_version = schema_version_;
  copy_name(h.application, application_);
  copy_name(h.schema, schema_);
  h.index_location = offset_;
  h.index_allocated_entries = std::max<std::uint64_t>(128, index_.size() + 1);
  std::vector<IndexEntry> index(h.index_allocated_entries, IndexEntry{});
  for (std::size_t i = 0; i < index_.size(); ++i) {
    const Entry& e = index_[i];
    index[i] = {e.frame, e.n, e.location, e.m, e.id, e.type, 0};
  }
  out_.write(reinterpret_cast<const char*>(index.data()), static_cast<std::streamsize>(index.size() * sizeof(IndexEntry)));
  offset_ += index.size() * sizeof(IndexEntry);
  // The namelist: packed names, an empty name after them, whole 64-byte entries, last byte 0.
  std::string names;
  for (const std::string& n : names_) names += n + '\0';
  const std::size_t entries = (names.size() + 1 + kNameEntry - 1) / kNameEntry;
  names.resize(entries * kNameEntry, '\0');
  h.namelist_location = offset_;
  h.namelist_allocated_entries = entries;
  out_.write(names.data(), static_cast<std::streamsize>(names.size()));
  out_.seekp(0);
  out_.write(reinterpret_cast<const char*>(&h), sizeof h);
  check("write");
  out_.close();
  check("close");
}

void GsdWriter::check(const char* what) {
  if (!out_) throw RunFailure(std::string("cannot ") + what + " " + name_ + " (disk full or not writable?)");
}

}  // namespace dragsim
