// One plain (uncompressed) HDF5 dataset of any rank, for the analysis outputs (force chains,
// fields) that h5py, ParaView and h5dump read as they are. Checkpoints have their own writer.
#pragma once
#include <hdf5.h>

#include <initializer_list>
#include <string>

namespace dragsim {

// An HDF5 file created (truncated) at `path` for writing, closed on the way out of an error;
// close() closes it and throws RunFailure naming `name` if libhdf5 cannot.
class H5OutputFile {
 public:
  H5OutputFile(const std::string& path, const std::string& name);
  ~H5OutputFile();
  H5OutputFile(const H5OutputFile&) = delete;
  H5OutputFile& operator=(const H5OutputFile&) = delete;
  hid_t id() const { return id_; }
  void close();

 private:
  hid_t id_;
  std::string name_;
};

// Writes `data` (row-major, dims as given) as dataset `name`; throws RunFailure naming the
// dataset and `path` (the file, for the message) if libhdf5 refuses.
void write_h5_dataset(hid_t file, const char* name, hid_t type, const void* data,
                      std::initializer_list<hsize_t> dims, const std::string& path);

}  // namespace dragsim
