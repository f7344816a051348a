// Where dragsim's own files are. An installed binary (PREFIX/bin/dragsim) uses what was
// installed beside it: PREFIX/share/dragsim (scenarios, plotting scripts) and
// PREFIX/<libdir>/hdf5/plugin (the zstd filter for h5py and h5dump). A binary in a build tree
// uses the source tree and the build's hdf5_plugins. No environment variable is needed.
#pragma once
#include <filesystem>
#include <string>

namespace dragsim {

struct Installation {
  bool installed = false;
  std::filesystem::path data;          // holds scenarios/ and tools/
  std::filesystem::path hdf5_plugins;  // libh5zstd.so
};

const Installation& installation();

// A scenario given by name ("demo", "paper/x.toml") when no such file exists here: the
// installation's scenarios/NAME or scenarios/NAME.toml. Anything else is returned as given.
std::string find_scenario(const std::string& name_or_path);

}  // namespace dragsim
