# The contact-event stream library (zstd frames of Cap'n Proto messages) and, with
# -DDRAGSIM_FUZZ=ON under clang, a libFuzzer harness for its reader.
# zstd comes from the dragsim_zstd target that checkpoint/ defines; the same lookup here
# keeps this directory buildable on its own (whichever directory runs first defines it).
if(NOT TARGET dragsim_zstd)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
  add_library(dragsim_zstd INTERFACE)
  target_link_libraries(dragsim_zstd INTERFACE PkgConfig::ZSTD)
endif()

capnp_generate_cpp(EVENTS_CAPNP_SRCS EVENTS_CAPNP_HDRS events.capnp)

# Rebuild any state of a finished run and measure it; never alter a run's files: the event
# stream, replay to a step, audit, inspect, the observer pass and the analyses on it.
# Links only downward (replay -> checkpoint -> engine).
file(GLOB REPLAY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(dragsim_replay STATIC ${REPLAY_SOURCES} ${EVENTS_CAPNP_SRCS})
# The generated header lands in the build tree as replay/events.capnp.h.
target_include_directories(dragsim_replay PUBLIC ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})
# An installed binary finds its scripts and plugin relative to itself (installation.hpp).
include(GNUInstallDirs)
target_compile_definitions(dragsim_replay PRIVATE DRAGSIM_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  DRAGSIM_INSTALL_DATADIR="${CMAKE_INSTALL_DATADIR}" DRAGSIM_INSTALL_LIBDIR="${CMAKE_INSTALL_LIBDIR}")
target_link_libraries(dragsim_replay PUBLIC dragsim_checkpoint CapnProto::capnp dragsim_zstd
                      PRIVATE Eigen3::Eigen nlohmann_json::nlohmann_json)

# CC=clang-14 CXX=clang++-14 cmake -B build-fuzz -DDRAGSIM_FUZZ=ON -DBUILD_TESTING=OFF, then
# build-fuzz/replay/fuzz_event_stream -max_total_time=60 CORPUS_DIR
# DRAGSIM_FUZZ is declared in the top-level CMakeLists.txt.
if(DRAGSIM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "DRAGSIM_FUZZ needs clang (libFuzzer); configure with CXX=clang++-14")
  endif()
  # Own copy of the sources, instrumented; the normal library stays uninstrumented.
  add_executable(fuzz_event_stream ${CMAKE_SOURCE_DIR}/tests/fuzz/fuzz_event_stream.cpp
                 event_stream.cpp ${EVENTS_CAPNP_SRCS})
  target_include_directories(fuzz_event_stream PRIVATE ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})
  target_compile_options(fuzz_event_stream PRIVATE -g -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_event_stream PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_event_stream PRIVATE CapnProto::capnp dragsim_zstd)
endif()
