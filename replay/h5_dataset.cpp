#include "replay/h5_dataset.hpp"

#include <vector>

#include "checkpoint/errors.hpp"

namespace dragsim {

void write_h5_dataset(hid_t file, const char* name, hid_t type, const void* data,
                      std::initializer_list<hsize_t> dims, const std::string& path) {
  const std::vector<hsize_t> shape(dims);
  const hid_t space = H5Screate_simple(static_cast<int>(shape.size()), shape.data(), nullptr);
  // No modification times in the file, so the same analysis gives the same bytes.
  const hid_t create = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_obj_track_times(create, false);
  const hid_t set = H5Dcreate2(file, name, type, space, H5P_DEFAULT, create, H5P_DEFAULT);
  H5Pclose(create);
  const herr_t status = set < 0 ? -1 : H5Dwrite(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data);
  if (set >= 0) H5Dclose(set);
  H5Sclose(space);
  if (status < 0) throw RunFailure("cannot write dataset " + std::string(name) + " in " + path);
}

}  // namespace dragsim
