#include "replay/installation.hpp"

namespace dragsim {
namespace fs = std::filesystem;

const Installation& installation() {
  static const Installation found = [] {
    Installation i;
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    const fs::path prefix = ec ? fs::path() : exe.parent_path().parent_path();
    if (!prefix.empty() && fs::is_directory(prefix / DRAGSIM_INSTALL_DATADIR / "dragsim" / "tools")) {
      i.installed = true;
      i.data = prefix / DRAGSIM_INSTALL_DATADIR / "dragsim";
      i.hdf5_plugins = prefix / DRAGSIM_INSTALL_LIBDIR / "hdf5" / "plugin";
    } else {
      i.data = DRAGSIM_SOURCE_DIR;
      i.hdf5_plugins = DRAGSIM_HDF5_PLUGIN_DIR;
    }
    return i;
  }();
  return found;
}

std::string find_scenario(const std::string& name) {
  std::error_code ec;
  if (name.empty() || fs::exists(name, ec)) return name;
  for (const std::string& candidate : {name, name + ".toml"}) {
    const fs::path p = installation().data / "scenarios" / candidate;
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  return name;
}

}  // namespace dragsim
