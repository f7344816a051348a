// libFuzzer harness for the event-stream reader (build: -DDRAGSIM_FUZZ=ON with clang).
// read_event_stream must never crash, hang or throw anything but EventStreamError, whatever
// the bytes. The first input byte picks what the rest is:
//   even: the whole file as is (the magic, frame headers, block structure);
//   odd:  the *content* of one data frame, wrapped after a valid magic + header in a frame
//         with a correct checksum, so the capnp parsing is fuzzed too (a fuzzer cannot
//         forge an xxhash checksum by mutation).
#include <unistd.h>
#include <zstd.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include "replay/event_stream.hpp"

namespace {

std::string temp_path(const char* what) {
  return "/tmp/dragsim-fuzz-" + std::to_string(::getpid()) + "-" + what;
}

// A valid empty stream's bytes (magic + header), made once with the real writer.
const std::string& stream_start() {
  static const std::string start = [] {
    const std::string p = temp_path("start");
    { dragsim::EventWriter w(p, "fuzz"); }
    std::string bytes;
    if (std::FILE* f = std::fopen(p.c_str(), "rb")) {
      char buf[4096];
      std::size_t n;
      while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) bytes.append(buf, n);
      std::fclose(f);
    }
    std::remove(p.c_str());
    return bytes;
  }();
  return start;
}

std::string wrap_as_frame(const std::uint8_t* data, std::size_t size) {
  ZSTD_CCtx* cctx = ZSTD_createCCtx();
  ZSTD_CCtx_setParameter(cctx, ZSTD_c_checksumFlag, 1);
  ZSTD_CCtx_setParameter(cctx, ZSTD_c_contentSizeFlag, 1);
  std::string out(ZSTD_compressBound(size), '\0');
  std::size_t n = ZSTD_compress2(cctx, out.data(), out.size(), data, size);
  ZSTD_freeCCtx(cctx);
  out.resize(ZSTD_isError(n) ? 0 : n);
  return stream_start() + out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::string file = (data[0] & 1) ? wrap_as_frame(data + 1, size - 1)
                                         : std::string(reinterpret_cast<const char*>(data + 1), size - 1);
  static const std::string path = temp_path("input");
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(file.data(), 1, file.size(), f);
  std::fclose(f);
  try {
    dragsim::StreamContents c = dragsim::read_event_stream(path);
    if (c.valid_bytes > c.file_bytes) __builtin_trap();  // the reader's own promise
  } catch (const dragsim::EventStreamError&) {
    // Not a stream at all: allowed.
  }
  dragsim::is_event_stream_file(path);
  return 0;
}
