// Plain HDF5 outputs of the analyses (h5_dataset.hpp).
#include "replay/h5_dataset.hpp"

#include <vector>

#include "checkpoint/errors.hpp"

namespace dragsim {

H5OutputFile::H5OutputFile(const std::string& path, const std::string& name)
    : id_(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT)), name_(name) {
  if (id_ < 0) throw RunFailure("cannot create " + name_);
}

H5OutputFile::~H5OutputFile() {
  if (id_ >= 0) H5Fclose(id_);
}

void H5OutputFile::close() {
  const hid_t id = id_;
  id_ = -1;
  if (H5Fclose(id) < 0) throw RunFailure("cannot close " + name_);
}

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
