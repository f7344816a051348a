// The envelope of a checkpoint file: the 512-byte user-block header in front of the HDF5
// part (magic, version, length, XXH64 checksums; layout at the top of checkpoint.cpp) and
// the crash-safe commit. It must never let unverified bytes through, never leave a
// temporary file behind on failure, and never replace the target before the new file is
// complete and on disk.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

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

std::uint64_t header_checksum(std::array<unsigned char, kUserBlock> header) {
  std::memset(header.data() + kHeaderChecksumOffset, 0, 8);
  Xxh64 h;
  h.update(header.data(), header.size());
  return h.digest();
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
  Xxh64 h;
  h.update(bytes.data() + kUserBlock, static_cast<std::size_t>(length) - kUserBlock);
  if (h.digest() != get_le(header.data() + kChecksumOffset, 8))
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
  Xxh64 body;
  body.update(image.data() + kUserBlock, image.size() - kUserBlock);
  put_le(header + kChecksumOffset, body.digest(), 8);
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
