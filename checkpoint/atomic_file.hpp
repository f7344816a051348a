// The one crash-safe write that every writer of a run's files uses: the bytes go to
// PATH.tmp, which is fsynced, closed, renamed over PATH, and then the folder is fsynced,
// so after a crash PATH is either the old file or the whole new one, never a part.
#pragma once
#include <cstddef>
#include <filesystem>
#include <functional>
#include <string>

namespace dragsim {

// Throws RunFailure naming the path and the system's reason (a full disk, say); no
// temporary file survives a failure.
void write_file_atomically(const std::filesystem::path& path, const void* data, std::size_t bytes);
void write_file_atomically(const std::filesystem::path& path, const std::string& text);

// For writers that fill the file themselves (an ofstream, libhdf5): `fill` writes the
// temporary path it is given, closes it checking the close (an ofstream's close() and its
// state, H5Fclose), and throws on failure; the file is then made durable and renamed as above.
void write_file_atomically(const std::filesystem::path& path,
                           const std::function<void(const std::string& temporary)>& fill);

}  // namespace dragsim
