# Checkpoint library (HDF5 + shuffle + zstd) and the standalone zstd plugin for HDF5 tools.
# Needs HDF5_* and the zstd variables from the top-level find_package calls.

if(NOT TARGET dragsim_zstd)
  # zstd: pkg-config first (Debian ships libzstd.pc), else a plain library search.
  if(PKG_CONFIG_FOUND)
    pkg_check_modules(ZSTD IMPORTED_TARGET libzstd)
  endif()
  add_library(dragsim_zstd INTERFACE)
  if(TARGET PkgConfig::ZSTD)
    target_link_libraries(dragsim_zstd INTERFACE PkgConfig::ZSTD)
  else()
    find_path(ZSTD_INCLUDE_DIR zstd.h REQUIRED)
    find_library(ZSTD_LIBRARY zstd REQUIRED)
    target_include_directories(dragsim_zstd INTERFACE ${ZSTD_INCLUDE_DIR})
    target_link_libraries(dragsim_zstd INTERFACE ${ZSTD_LIBRARY})
  endif()
endif()

# The flags that fix the bits of the state, for build_fingerprint() (ARCHITECTURE.md P5).
# Warnings do not change results, so they are left out.
string(TOUPPER "${CMAKE_BUILD_TYPE}" _ckpt_config)
get_directory_property(_ckpt_options COMPILE_OPTIONS)
get_target_property(_ckpt_engine_options dragsim_engine COMPILE_OPTIONS)
if(_ckpt_engine_options)
  list(APPEND _ckpt_options ${_ckpt_engine_options})  # the engine inherits the folder's too
  list(REMOVE_DUPLICATES _ckpt_options)
endif()
set(_ckpt_flags "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${_ckpt_config}}")
foreach(_opt IN LISTS _ckpt_options)
  if(NOT _opt MATCHES "^-W")
    string(APPEND _ckpt_flags " ${_opt}")
  endif()
endforeach()
string(STRIP "${_ckpt_flags}" _ckpt_flags)
string(REGEX REPLACE " +" " " _ckpt_flags "${_ckpt_flags}")

set(DRAGSIM_HDF5_PLUGIN_DIR "${CMAKE_BINARY_DIR}/hdf5_plugins")

# What a restart reads: the checkpoint file and its envelope, the stored scenario's schema,
# the run directory's layout, the one restore and the one crash-safe write.
add_library(dragsim_checkpoint STATIC checkpoint.cpp envelope.cpp zstd_filter.c atomic_file.cpp restore.cpp
            run_directory.cpp scenario.cpp source_version.cpp digest_text.cpp)
add_dependencies(dragsim_checkpoint dragsim_source_version)
target_include_directories(dragsim_checkpoint PRIVATE ${CMAKE_BINARY_DIR}/generated)
target_include_directories(dragsim_checkpoint PUBLIC ${CMAKE_SOURCE_DIR})
target_include_directories(dragsim_checkpoint SYSTEM PUBLIC ${HDF5_INCLUDE_DIRS})
target_compile_definitions(dragsim_checkpoint PRIVATE DRAGSIM_CXX_FLAGS="${_ckpt_flags}"
  # Public so the tests can point h5py and h5dump at the plugin.
  PUBLIC DRAGSIM_HDF5_PLUGIN_DIR="${DRAGSIM_HDF5_PLUGIN_DIR}" ${HDF5_DEFINITIONS})
target_link_libraries(dragsim_checkpoint PUBLIC dragsim_engine ${HDF5_C_LIBRARIES} nlohmann_json::nlohmann_json
                      tomlplusplus::tomlplusplus PRIVATE dragsim_zstd dragsim_xxhash)

# The same filter as a plugin that libhdf5 dlopens: HDF5_PLUGIN_PATH=<build>/hdf5_plugins.
add_library(h5zstd_plugin MODULE zstd_filter.c)
target_include_directories(h5zstd_plugin PRIVATE ${CMAKE_SOURCE_DIR})
target_include_directories(h5zstd_plugin SYSTEM PRIVATE ${HDF5_INCLUDE_DIRS})
target_compile_definitions(h5zstd_plugin PRIVATE DRAGSIM_ZSTD_PLUGIN ${HDF5_DEFINITIONS})
find_package(Threads REQUIRED)  # the filter's per-thread compression context
target_link_libraries(h5zstd_plugin PRIVATE ${HDF5_C_LIBRARIES} dragsim_zstd Threads::Threads)
set_target_properties(h5zstd_plugin PROPERTIES OUTPUT_NAME h5zstd PREFIX "lib"
  LIBRARY_OUTPUT_DIRECTORY "${DRAGSIM_HDF5_PLUGIN_DIR}" C_VISIBILITY_PRESET hidden)
# Installed beside the binary's prefix, where an installed dragsim points its children
# (replay/installation.hpp), and where h5py and h5dump find it with HDF5_PLUGIN_PATH.
include(GNUInstallDirs)
install(TARGETS h5zstd_plugin LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/hdf5/plugin)
# Tests that run h5py or h5dump need the plugin built.
add_dependencies(dragsim_checkpoint h5zstd_plugin)

# -DDRAGSIM_FUZZ=ON under clang: libFuzzer harnesses for the checkpoint reader, e.g.
# build-fuzz/checkpoint/fuzz_checkpoint -max_total_time=60 CORPUS_DIR (the envelope) and
# build-fuzz/checkpoint/fuzz_checkpoint_body -max_total_time=60 CORPUS_DIR (re-sealed
# inputs, so libhdf5 and the checks after it).
if(DRAGSIM_FUZZ)
  add_executable(fuzz_checkpoint ${CMAKE_SOURCE_DIR}/tests/fuzz/fuzz_checkpoint.cpp)
  target_compile_options(fuzz_checkpoint PRIVATE -g -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_checkpoint PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_checkpoint PRIVATE dragsim_checkpoint)

  add_executable(fuzz_checkpoint_body ${CMAKE_SOURCE_DIR}/tests/fuzz/fuzz_checkpoint_body.cpp)
  target_compile_options(fuzz_checkpoint_body PRIVATE -g -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_checkpoint_body PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_checkpoint_body PRIVATE dragsim_checkpoint dragsim_xxhash)
endif()
