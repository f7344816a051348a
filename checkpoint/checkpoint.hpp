// Checkpoint files: one HDF5 file per checkpoint holding everything a step reads (the
// engine's EngineState), the resolved scenario, a build fingerprint and the state digest.
// Datasets use shuffle + zstd (filter 32015, registered in-process; chunks are plain zstd
// frames). A whole-file checksum sits in the HDF5 user block and is verified before
// libhdf5 ever opens the file. Writes are crash-safe: temporary file, fsync, rename,
// fsync of the directory.
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>

#include "engine/simulation.hpp"

namespace dragsim {

struct CheckpointError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct CheckpointMeta {
  long step = 0;
  std::uint64_t state_digest = 0;
  bool has_tracer = false;
  std::string scenario_toml;    // the resolved scenario of the run
  std::string fingerprint;      // build_fingerprint() of the writer
  std::string provenance;       // JSON text: run id, branched-from, ...
  std::uint64_t events_offset = 0;  // byte length of the event stream at this step
};

struct Checkpoint {
  EngineState state;
  CheckpointMeta meta;
};

// Format version, endianness, type sizes, compiler and the flags that fix the bits.
std::string build_fingerprint();

// The part of a fingerprint that fixes the bits: the format version, the byte order and
// type sizes, the flags that can change values (contraction, fast-math, ISA and FPU mode),
// the FPU mode and the digest function; not the compiler's name or version, its -O level,
// -g or defines (g++ and clang++ builds give the same bits: tests/compare_compilers.sh).
// Two builds with the same contract replay each other's files bitwise, or the digests say not.
std::string arithmetic_contract(const std::string& fingerprint);

// Files written before the state digest became XXH64 (2026-12-15) record digests of the
// earlier function: their states restore bitwise, but this build cannot check their digests.
bool predates_xxh64_digest(const std::string& fingerprint);

// Registers the zstd filter (id 32015) with libhdf5; idempotent.
void register_zstd_filter();

// Writes `path` crash-safely; returns the file size in bytes. Throws CheckpointError with
// a message naming the path and the cause (e.g. a full disk) and leaves no partial file.
std::uint64_t write_checkpoint(const std::string& path, const EngineState& state, const CheckpointMeta& meta);

// Verifies the user-block magic and checksum, then reads. Throws CheckpointError naming
// the problem (not a checkpoint, truncated, checksum mismatch, missing dataset, ...).
Checkpoint read_checkpoint(const std::string& path);

// Reads only the metadata (still verifying the checksum).
CheckpointMeta read_checkpoint_meta(const std::string& path);

// True when the file starts with the checkpoint magic bytes (cheap, no checksum).
bool is_checkpoint_file(const std::string& path);

// Bytes the raw state would take uncompressed (for the compression ratio).
std::uint64_t raw_state_bytes(const EngineState& state);

}  // namespace dragsim
