// What a dragsim file is and holds.
#pragma once
#include <string>

namespace dragsim {

// Prints a checkpoint's or an event stream's header, fingerprint, step range and digest,
// recognising the file by its magic bytes.
int inspect_command(const std::string& path);

}  // namespace dragsim
