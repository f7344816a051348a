#include "checkpoint/source_version.hpp"

#include "source_version.h"  // generated in the build tree

namespace dragsim {

const char* source_version() { return DRAGSIM_SOURCE_VERSION; }

}  // namespace dragsim
