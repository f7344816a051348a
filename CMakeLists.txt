cmake_minimum_required(VERSION 3.20)
# C is enabled because CapnProto's find module needs a C compiler (see PITFALLS.md).
project(dragsim VERSION 0.9.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# Determinism (ARCHITECTURE.md P4): no FMA contraction, no fast-math, SSE2 doubles.
set(CMAKE_CXX_FLAGS_RELEASE "-O2")
add_compile_options(-ffp-contract=off -fno-fast-math -Wall -Wextra)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64")
  add_compile_options(-msse2 -mfpmath=sse)
endif()

# libFuzzer harnesses for the file readers (tests/fuzz/), clang only; everything is then
# instrumented for coverage and built with the address and UB sanitizers.
option(DRAGSIM_FUZZ "Build the libFuzzer harnesses for the file readers (clang only)" OFF)
if(DRAGSIM_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# The Python module (python/) links the static libraries into a shared object, so they are
# position independent; without semantic interposition the compiler may still inline and call
# directly, as in the executable (PIE already, Debian's default). Values never change.
option(DRAGSIM_PYTHON "Build the Python module dragsim (pybind11) into BUILD/python" ON)
if(DRAGSIM_FUZZ)
  set(DRAGSIM_PYTHON OFF)
endif()
if(DRAGSIM_PYTHON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
  add_compile_options(-fno-semantic-interposition)
endif()

find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(PkgConfig)
find_package(CapnProto REQUIRED)
# Debian's libxxhash (libxxhash-dev): the state digest and the checkpoint checksums are XXH64.
find_path(XXHASH_INCLUDE_DIR xxhash.h REQUIRED)
find_library(XXHASH_LIBRARY xxhash REQUIRED)
add_library(dragsim_xxhash INTERFACE)
target_include_directories(dragsim_xxhash SYSTEM INTERFACE ${XXHASH_INCLUDE_DIR})
target_link_libraries(dragsim_xxhash INTERFACE ${XXHASH_LIBRARY})

file(GLOB ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/engine/*.cpp)
# The AVX2 and AVX-512 pair loops are chosen at run time (engine/pair_forces.hpp); only
# their files get those instructions, never FMA. Elsewhere they are left out and the scalar
# loop stands in. One switch for all: CMake builds the vector files exactly when the code
# expects them.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64" AND CMAKE_SIZEOF_VOID_P EQUAL 8)
  set(DRAGSIM_AVX2_KERNEL 1)
  set_source_files_properties(${CMAKE_SOURCE_DIR}/engine/pair_forces_avx2.cpp PROPERTIES
                              COMPILE_OPTIONS "-mavx2;-mno-fma;-Wno-psabi")
  set_source_files_properties(${CMAKE_SOURCE_DIR}/engine/pair_forces_avx512.cpp ${CMAKE_SOURCE_DIR}/engine/kick_drift_avx512.cpp PROPERTIES
                              COMPILE_OPTIONS "-mavx512f;-mavx512dq;-mbmi2;-ffp-contract=off;-Wno-psabi;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>")
# -mno-fma cannot keep FMA out of AVX-512 code (GCC enables its FMA patterns with AVX-512F;
# clang's AVX-512F needs its FMA feature, and -mno-fma switches AVX-512 off): only
# -ffp-contract=off keeps multiplies and adds apart there, so these files repeat it; ctest
# EngineHasNoFusedMultiplyAdd checks the library for FMA instructions. (GCC 12 warns that
# _mm512_sqrt_pd's undefined pass-through operand is uninitialized.)
else()
  set(DRAGSIM_AVX2_KERNEL 0)
  list(FILTER ENGINE_SOURCES EXCLUDE REGEX "_avx(2|512)\\.cpp$")
endif()
add_library(dragsim_engine STATIC ${ENGINE_SOURCES})
target_include_directories(dragsim_engine PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(dragsim_engine PUBLIC OpenMP::OpenMP_CXX PRIVATE dragsim_xxhash)
target_compile_definitions(dragsim_engine PRIVATE DRAGSIM_AVX2_KERNEL=${DRAGSIM_AVX2_KERNEL})
# The source version (git commit, modified or not) is looked up at every build.
add_custom_target(dragsim_source_version
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DOUT=${CMAKE_BINARY_DIR}/generated/source_version.h
          -P ${CMAKE_SOURCE_DIR}/tools/source_version.cmake
  BYPRODUCTS ${CMAKE_BINARY_DIR}/generated/source_version.h)

add_subdirectory(checkpoint)
add_subdirectory(replay)

# The commands that start runs or summarise many (CLI, run driver, sweep, fit, export):
# tools -> replay -> checkpoint -> engine, each a library that links only downward.
file(GLOB TOOLS_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tools/src/*.cpp)
list(FILTER TOOLS_SOURCES EXCLUDE REGEX "main\\.cpp$")
add_library(dragsim_app STATIC ${TOOLS_SOURCES})
target_link_libraries(dragsim_app PUBLIC Eigen3::Eigen dragsim_replay tomlplusplus::tomlplusplus
                      nlohmann_json::nlohmann_json)

if(DRAGSIM_PYTHON)
  # Debian's interpreter, which has numpy (a pyenv python3 on the PATH does not: PITFALLS.md).
  if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python_EXECUTABLE /usr/bin/python3)
  endif()
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG REQUIRED)
  add_subdirectory(python)
endif()

add_executable(dragsim tools/src/main.cpp)
target_compile_definitions(dragsim PRIVATE DRAGSIM_VERSION="${PROJECT_VERSION}")
target_link_libraries(dragsim PRIVATE dragsim_app CLI11::CLI11)
set_target_properties(dragsim PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

# Installed: bin/dragsim, the HDF5 plugin (checkpoint/), and under share/dragsim the scenarios
# and the plotting scripts, which an installed dragsim finds next to itself
# (replay/installation.hpp). `cmake --install build --prefix PREFIX`, or a .deb by CPack.
include(GNUInstallDirs)
install(TARGETS dragsim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY scenarios/ DESTINATION ${CMAKE_INSTALL_DATADIR}/dragsim/scenarios)
install(FILES tools/plot_fields.py tools/plot_surface.py tools/plot_chains.py tools/plot_drag_law.py
              tools/sweep_results.py tools/make_reproduction.py
        DESTINATION ${CMAKE_INSTALL_DATADIR}/dragsim/tools)

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME dragsim)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "dragsim developers <dragsim@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "deterministic 2D DEM simulator of a disk dragged through granular matter")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
# The shared libraries' packages come from dpkg-shlibdeps; the plots need Debian's Python.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "python3-numpy, python3-matplotlib, python3-h5py")
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
include(CPack)

include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
