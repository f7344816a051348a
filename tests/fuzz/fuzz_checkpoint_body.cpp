// libFuzzer harness for the checkpoint reader *below* the envelope (build: -DDRAGSIM_FUZZ=ON
// with clang and libxxhash-dev). fuzz_checkpoint.cpp feeds raw bytes, which the envelope's
// XXH64 checksums refuse before libhdf5 sees them; here every input is re-sealed first, so
// libhdf5 and our own checks after it (types, shapes, "every length is checked against
// /bodies/x", the zstd filter on damaged chunks) are what gets fuzzed.
//
// An input is a whole checkpoint file (seed the corpus with real ones). Bytes [0, 512) are
// ignored and rewritten the way envelope.cpp's seal() writes them (magic, version, user
// block size, length, XXH64 of [512, size), XXH64 of the header with its own field read as
// zero), calling libxxhash itself rather than the envelope's code, so that a mistake there
// shows up as inputs refused at the envelope (coverage would stay at the old harness's).
// The custom mutator only mutates bytes from 512 on and re-seals, so corpus entries and
// crash files are valid envelopes that `dragsim` itself would hand to libhdf5.
//
// read_checkpoint must end in a Checkpoint or a CheckpointError (or InputError); any other
// exception, a crash, an ASan/UBSan report, a leak or a hang is a bug. UBSan reports are
// made fatal below so that libFuzzer records them, and a request past ASan's largest
// allocation returns null (operator new throws std::bad_alloc) as it does outside ASan:
// the reader turns bad_alloc into CheckpointError, libhdf5 fails the call.
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/errors.hpp"

extern "C" std::size_t LLVMFuzzerMutate(std::uint8_t* data, std::size_t size, std::size_t max_size);

extern "C" const char* __ubsan_default_options() { return "halt_on_error=1:print_stacktrace=1"; }
extern "C" const char* __asan_default_options() { return "allocator_may_return_null=1"; }

namespace {

// The header layout of format version 1 (checkpoint.cpp, "Layout").
constexpr std::size_t kUserBlock = 512;
constexpr char kMagic[16] = "DRAGSIM-CKPT";  // then NUL padding to 16
constexpr std::uint32_t kEnvelopeVersion = 1;
constexpr std::size_t kLengthOffset = 24, kChecksumOffset = 32, kHeaderChecksumOffset = 40;

void put_le(std::uint8_t* p, std::uint64_t v, int bytes) {
  for (int k = 0; k < bytes; ++k) p[k] = static_cast<std::uint8_t>(v >> (8 * k));
}

// Rewrites bytes [0, 512) of an image of at least 512 bytes so that the envelope accepts it.
void reseal(std::uint8_t* image, std::size_t size) {
  std::memset(image, 0, kUserBlock);
  std::memcpy(image, kMagic, sizeof kMagic);
  put_le(image + 16, kEnvelopeVersion, 4);
  put_le(image + 20, kUserBlock, 4);
  put_le(image + kLengthOffset, size, 8);
  put_le(image + kChecksumOffset, XXH64(image + kUserBlock, size - kUserBlock, 0), 8);
  put_le(image + kHeaderChecksumOffset, XXH64(image, kUserBlock, 0), 8);  // its own field is zero here
}

bool verbose() {
  static const bool v = std::getenv("DRAGSIM_FUZZ_VERBOSE") != nullptr;
  return v;
}

}  // namespace

// Mutates only the HDF5 part, then re-seals (inputs shorter than the header get a zero one).
extern "C" std::size_t LLVMFuzzerCustomMutator(std::uint8_t* data, std::size_t size, std::size_t max_size,
                                               unsigned int /*seed*/) {
  if (max_size <= kUserBlock) return LLVMFuzzerMutate(data, size, max_size);  // -max_len too small
  if (size < kUserBlock) {
    std::memmove(data + kUserBlock, data, std::min(size, max_size - kUserBlock));
    size = kUserBlock + std::min(size, max_size - kUserBlock);
  }
  const std::size_t body = LLVMFuzzerMutate(data + kUserBlock, size - kUserBlock, max_size - kUserBlock);
  reseal(data, kUserBlock + body);
  return kUserBlock + body;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // Seeds and inputs given on the command line are re-sealed here too (a no-op on the
  // mutator's own outputs); a short input becomes an HDF5 part after an empty header.
  std::vector<std::uint8_t> image;
  if (size < kUserBlock) {
    image.assign(kUserBlock, 0);
    image.insert(image.end(), data, data + size);
  } else {
    image.assign(data, data + size);
  }
  reseal(image.data(), image.size());

  static const std::string path = "/tmp/dragsim-fuzz-ckpt-body-" + std::to_string(::getpid()) + ".h5";
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr || std::fwrite(image.data(), 1, image.size(), f) != image.size() || std::fclose(f) != 0) {
    std::perror(path.c_str());
    std::abort();  // a harness failure, not a finding: stop rather than fuzz nothing
  }
  try {
    const dragsim::Checkpoint c = dragsim::read_checkpoint(path);
    if (verbose()) std::fprintf(stderr, "accepted: step %ld, %zu bodies\n", c.state.step, c.state.bodies.size());
  } catch (const dragsim::CheckpointError& e) {
    if (verbose()) std::fprintf(stderr, "refused: %s\n", e.what());
  } catch (const dragsim::InputError& e) {
    if (verbose()) std::fprintf(stderr, "refused (InputError): %s\n", e.what());
  }
  // Anything else propagates: libFuzzer reports an uncaught exception as a crash.
  return 0;
}
