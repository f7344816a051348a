/* The zstd filter for HDF5 (registered id 32015, "zstd"): each chunk is one plain zstd
 * frame, so files written here read anywhere the standard 32015 plugin exists, and ours
 * reads theirs. Built twice from zstd_filter.c: into dragsim_checkpoint (registered
 * in-process) and as the plugin libh5zstd.so for h5dump, h5py and ParaView. */
#pragma once
#include <hdf5.h>

#ifdef __cplusplus
extern "C" {
#endif

#define DRAGSIM_ZSTD_FILTER_ID 32015
#define DRAGSIM_ZSTD_DEFAULT_LEVEL 3

/* The filter's class, for H5Zregister. */
const H5Z_class2_t* dragsim_zstd_filter_class(void);

#ifdef __cplusplus
}
#endif
