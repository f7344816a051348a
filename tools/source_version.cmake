# Writes OUT (a header) with DRAGSIM_SOURCE_VERSION: "git <commit>" plus " (modified)" when
# the sources the build compiles (engine, checkpoint, replay, tools, CMakeLists.txt; tracked or
# not, ignored files aside) differ from it, or, without git, "sha256 <hash of the sources>".
# Run at every build (cmake -P), so a rebuilt binary never reports a stale version; the
# header is rewritten only when the text changes, so an unchanged tree rebuilds nothing.
# Usage: cmake -DSOURCE_DIR=... -DOUT=... -P source_version.cmake
set(version "")
find_program(GIT git)
if(GIT AND EXISTS "${SOURCE_DIR}/.git")
  execute_process(COMMAND ${GIT} -C "${SOURCE_DIR}" rev-parse HEAD OUTPUT_VARIABLE commit
                  OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE git_failed ERROR_QUIET)
  if(NOT git_failed)
    # Untracked files count where the build globs sources (a new .cpp is compiled in).
    execute_process(COMMAND ${GIT} -C "${SOURCE_DIR}" status --porcelain -- engine checkpoint replay tools
                            CMakeLists.txt
                    OUTPUT_VARIABLE changes OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
    set(version "git ${commit}")
    if(changes)
      string(APPEND version " (modified)")
    endif()
  endif()
endif()
if(version STREQUAL "")
  file(GLOB_RECURSE sources RELATIVE "${SOURCE_DIR}" "${SOURCE_DIR}/engine/*" "${SOURCE_DIR}/checkpoint/*"
       "${SOURCE_DIR}/replay/*" "${SOURCE_DIR}/tools/*" "${SOURCE_DIR}/CMakeLists.txt")
  list(SORT sources)
  set(all "")
  foreach(f IN LISTS sources)
    file(SHA256 "${SOURCE_DIR}/${f}" h)
    string(APPEND all "${f} ${h}\n")
  endforeach()
  string(SHA256 digest "${all}")
  set(version "sha256 ${digest} (no git: a hash of the sources)")
endif()
set(text "#define DRAGSIM_SOURCE_VERSION \"${version}\"\n")
if(EXISTS "${OUT}")
  file(READ "${OUT}" old)
endif()
if(NOT "${old}" STREQUAL "${text}")
  file(WRITE "${OUT}" "${text}")
endif()
