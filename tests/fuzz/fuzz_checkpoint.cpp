// libFuzzer harness for the checkpoint reader (build: -DDRAGSIM_FUZZ=ON with clang).
// Whatever the bytes, read_checkpoint must end in a Checkpoint or a CheckpointError: never
// a crash, a hang or any other exception. The whole-file checksum is checked before
// libhdf5 sees the file, so this fuzzes our envelope and the gate in front of libhdf5;
// fuzz_checkpoint_body.cpp re-seals its inputs and fuzzes what lies behind it.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include "checkpoint/checkpoint.hpp"

// UBSan reports are recoverable by default: make them fatal, so that libFuzzer records them.
extern "C" const char* __ubsan_default_options() { return "halt_on_error=1:print_stacktrace=1"; }

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = "/tmp/dragsim-fuzz-ckpt-" + std::to_string(::getpid()) + ".h5";
  if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
    std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  try {
    (void)dragsim::read_checkpoint(path);
  } catch (const dragsim::CheckpointError&) {
  }
  (void)dragsim::is_checkpoint_file(path);
  return 0;
}
