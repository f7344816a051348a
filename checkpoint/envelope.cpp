// The envelope of a checkpoint file: the 512-byte user-block header in front of the HDF5
// part (magic, version, length, XXH64 checksums; layout at the top of checkpoint.cpp), and
// the checkpoint's durable write through write_file_atomically. It must never let unverified
// bytes through, never leave a temporary file behind on failure, and never replace the
// target before the new file is complete and on disk.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"

namespace dragsim {
namespace {

constexpr char kMagic[16] = "DRAGSIM-CKPT";  // 12 letters, then NUL padding to 16
constexpr std::size_t kMagicLength = 13;     // the letters and the first NUL
constexpr std::uint32_t kEnvelopeVersion = 1;
constexpr std::size_t kUserBlock = 512;
constexpr std::size_t kChecksumOffset = 32, kHeaderChecksumOffset = 40;

// XXH64 (seed 0) of n bytes, from Debian's libxxhash: the same algorithm as the hand-written
// copy it replaces, so every checkpoint's checksums keep their values.
std::uint64_t xxh64(const unsigned char* p, std::size_t n) { return XXH64(p, n, 0); }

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

std::uint64_t header_checksum(std::array<unsigned char, kUserBlock> header) {
  std::memset(header.data() + kHeaderChecksumOffset, 0, 8);
  return xxh64(header.data(), header.size());
}

}  // namespace

namespace envelope {

// Reads the whole file once and checks magic, version, length and both checksums on those
// bytes, without libhdf5. Returns the verified bytes, so that libhdf5 opens exactly what
// was checked (never the file again, which could have been replaced meanwhile).
std::vector<unsigned char> load_verified(const std::string& path) {
  Fd f;
  f.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (f.fd < 0) fail_errno("cannot open checkpoint", path);
  struct stat st;
  if (::fstat(f.fd, &st) != 0) fail_errno("cannot stat checkpoint", path);
  const auto size = static_cast<std::uint64_t>(st.st_size);
  if (size == 0) throw CheckpointError("checkpoint " + path + " is empty (truncated, or not a dragsim checkpoint)");
  std::vector<unsigned char> bytes;
  try {
    bytes.resize(static_cast<std::size_t>(size));
  } catch (const std::bad_alloc&) {
    throw CheckpointError("checkpoint " + path + " is too large to read (" + std::to_string(size) + " bytes)");
  }
  if (!read_at(f.fd, bytes.data(), bytes.size(), 0)) fail_errno("cannot read checkpoint", path);

  std::array<unsigned char, kUserBlock> header{};
  const std::size_t have = static_cast<std::size_t>(std::min<std::uint64_t>(size, kUserBlock));
  std::memcpy(header.data(), bytes.data(), have);
  if (std::memcmp(header.data(), kMagic, std::min(have, kMagicLength)) != 0)
    throw CheckpointError(path + " is not a dragsim checkpoint (no DRAGSIM-CKPT magic)");
  if (size < kUserBlock)
    throw CheckpointError("checkpoint " + path + " is truncated: " + std::to_string(size) +
                          " bytes, shorter than its 512-byte header");
  if (std::memcmp(header.data(), kMagic, sizeof kMagic) != 0 ||
      get_le(header.data() + kHeaderChecksumOffset, 8) != header_checksum(header))
    throw CheckpointError("checkpoint " + path + " has a damaged header (header checksum mismatch)");
  const auto version = static_cast<std::uint32_t>(get_le(header.data() + 16, 4));
  if (version != kEnvelopeVersion)
    throw CheckpointError("checkpoint " + path + " has format version " + std::to_string(version) +
                          "; this build reads version " + std::to_string(kEnvelopeVersion));
  if (get_le(header.data() + 20, 4) != kUserBlock)
    throw CheckpointError("checkpoint " + path + " has a damaged header (user block size)");
  const std::uint64_t length = get_le(header.data() + 24, 8);
  if (size < length)
    throw CheckpointError("checkpoint " + path + " is truncated: " + std::to_string(size) + " of " +
                          std::to_string(length) + " bytes");
  if (size > length)
    throw CheckpointError("checkpoint " + path + " has " + std::to_string(size) + " bytes but its header says " +
                          std::to_string(length) + ": trailing data, the file is damaged");
  if (xxh64(bytes.data() + kUserBlock, static_cast<std::size_t>(length) - kUserBlock) !=
      get_le(header.data() + kChecksumOffset, 8))
    throw CheckpointError("checkpoint " + path + ": checksum mismatch, the file is damaged");
  return bytes;
}

// Fills the header of a complete file image whose HDF5 part starts at byte 512.
void seal(std::vector<unsigned char>& image) {
  // The HDF5 superblock must start right after our header (the user block sizes agree).
  if (image.size() < kUserBlock + 8 || std::memcmp(image.data() + kUserBlock, "\x89HDF\r\n\x1a\n", 8) != 0)
    throw CheckpointError("the HDF5 image has no superblock after its 512-byte user block");
  unsigned char* header = image.data();
  std::memset(header, 0, kUserBlock);
  std::memcpy(header, kMagic, sizeof kMagic);
  put_le(header + 16, kEnvelopeVersion, 4);
  put_le(header + 20, kUserBlock, 4);
  put_le(header + 24, image.size(), 8);
  put_le(header + kChecksumOffset, xxh64(image.data() + kUserBlock, image.size() - kUserBlock), 8);
  std::array<unsigned char, kUserBlock> copy;
  std::memcpy(copy.data(), header, kUserBlock);
  put_le(header + kHeaderChecksumOffset, header_checksum(copy), 8);
}

std::uint64_t write_durably(const std::string& path, const std::vector<unsigned char>& image) {
  try {
    write_file_atomically(path, image.data(), image.size());
  } catch (const RunFailure& e) {
    throw CheckpointError(e.what());
  }
  return image.size();
}

}  // namespace envelope

bool is_checkpoint_file(const std::string& path) {
  Fd f;
  f.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  unsigned char head[sizeof kMagic];
  return f.fd >= 0 && read_at(f.fd, head, sizeof head, 0) && std::memcmp(head, kMagic, sizeof kMagic) == 0;
}

}  // namespace dragsim
