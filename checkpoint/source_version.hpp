// The sources this build was made from: "git <commit>", with " (modified)" when the tracked
// files differed from it, or a hash of the sources where there was no git
// (tools/source_version.cmake, run at every build). Runs, summaries and checkpoints record it,
// so that a published number can be traced to the exact code.
#pragma once

namespace dragsim {

const char* source_version();

}  // namespace dragsim
