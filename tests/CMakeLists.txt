find_package(GTest REQUIRED)
include(GoogleTest)

# Fast suites: run in CI by tools/test.sh.
file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(dragsim_tests ${TEST_SOURCES})
target_link_libraries(dragsim_tests PRIVATE dragsim_app GTest::gtest_main)
target_compile_definitions(dragsim_tests PRIVATE
  DRAGSIM_SOURCE_DIR="${CMAKE_SOURCE_DIR}" DRAGSIM_BINARY="$<TARGET_FILE:dragsim>")
add_dependencies(dragsim_tests dragsim)
# A preload library that sets FTZ/DAZ before dragsim's main (test_cli: main must clear them).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  add_library(ftz_preload MODULE ${CMAKE_CURRENT_SOURCE_DIR}/ftz_preload.c)
  add_dependencies(dragsim_tests ftz_preload)
  target_compile_definitions(dragsim_tests PRIVATE DRAGSIM_FTZ_PRELOAD="$<TARGET_FILE:ftz_preload>")
endif()
# Passive OpenMP waits: the thread-count tests oversubscribe 2 cores with 8 threads.
gtest_discover_tests(dragsim_tests DISCOVERY_TIMEOUT 60
  PROPERTIES TIMEOUT 600 ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE")

# A team smaller than the engine's thread count (OpenMP gives 2 of the 3 asked for).
add_test(NAME SmallerOpenMPTeamIsBitwiseOneThread
  COMMAND dragsim_tests --gtest_filter=Determinism.ThreeThreadsOnAnOpenMPTeamOfTwoAreOneThreadsBits)
set_tests_properties(SmallerOpenMPTeamIsBitwiseOneThread PROPERTIES TIMEOUT 600
  ENVIRONMENT "OMP_THREAD_LIMIT=2;OMP_WAIT_POLICY=PASSIVE;DRAGSIM_EXPECT_TEAM_OF_TWO=1")
# The stability scan on such a team: its 3-thread engines get 2 threads and equal shares.
add_test(NAME StateHealthOnASmallerOpenMPTeam COMMAND dragsim_tests --gtest_filter=StateHealth.*)
set_tests_properties(StateHealthOnASmallerOpenMPTeam PROPERTIES TIMEOUT 300
  ENVIRONMENT "OMP_THREAD_LIMIT=2;OMP_WAIT_POLICY=PASSIVE")

# Slow suites (full 210 x 105 box): label "slow"; `tools/test.sh --slow` runs them.
file(GLOB SLOW_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/slow/test_*.cpp)
if(SLOW_SOURCES)
  add_executable(dragsim_slow_tests ${SLOW_SOURCES})
  target_link_libraries(dragsim_slow_tests PRIVATE dragsim_app GTest::gtest_main)
  target_compile_definitions(dragsim_slow_tests PRIVATE
    DRAGSIM_SOURCE_DIR="${CMAKE_SOURCE_DIR}" DRAGSIM_BINARY="$<TARGET_FILE:dragsim>")
  gtest_discover_tests(dragsim_slow_tests DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS slow TIMEOUT 3600)
endif()

# Benchmarks (tests/bench/): built, never run by ctest.
add_executable(dragsim_work_precision ${CMAKE_CURRENT_SOURCE_DIR}/bench/work_precision.cpp)
target_link_libraries(dragsim_work_precision PRIVATE dragsim_app)
add_executable(dragsim_step_profile ${CMAKE_CURRENT_SOURCE_DIR}/bench/step_profile.cpp)
target_link_libraries(dragsim_step_profile PRIVATE dragsim_app)
add_executable(dragsim_team_efficiency ${CMAKE_CURRENT_SOURCE_DIR}/bench/team_efficiency.cpp)
target_link_libraries(dragsim_team_efficiency PRIVATE dragsim_app)
add_executable(dragsim_size_ratio ${CMAKE_CURRENT_SOURCE_DIR}/bench/size_ratio.cpp)
target_link_libraries(dragsim_size_ratio PRIVATE dragsim_app)

# A sweep through a real single-node Slurm (root, slurm-wlm and munge, which tools/setup.sh
# installs); skipped with a notice (exit 77) only when not root, failed when Slurm is broken.
add_test(NAME SlurmSweepEqualsLocalSweep
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/slurm/test_slurm.sh $<TARGET_FILE:dragsim> ${CMAKE_SOURCE_DIR})
set_tests_properties(SlurmSweepEqualsLocalSweep PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)

# An install into a temporary prefix and the CPack .deb, each run from its own files.
add_test(NAME InstallAndDebianPackageRunTheDemo
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/install/test_install.sh ${CMAKE_BINARY_DIR})
# Serial: cpack builds the preinstall target in the live build tree.
set_tests_properties(InstallAndDebianPackageRunTheDemo PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)

# The Python module (python/) against the CLI it wraps, with Debian's interpreter.
if(DRAGSIM_PYTHON)
  add_test(NAME PythonModuleEqualsTheCli
           COMMAND /usr/bin/python3 -m unittest -v test_module
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(PythonModuleEqualsTheCli PROPERTIES TIMEOUT 300 ENVIRONMENT
    "PYTHONPATH=${CMAKE_BINARY_DIR}/python;DRAGSIM_BINARY=$<TARGET_FILE:dragsim>;DRAGSIM_SOURCE_DIR=${CMAKE_SOURCE_DIR};HDF5_PLUGIN_PATH=${DRAGSIM_HDF5_PLUGIN_DIR};OMP_WAIT_POLICY=PASSIVE")
endif()

# The reproduction's pipeline on a tiny box: sweeps, analyses, fits, dragsim yield, plots.
add_test(NAME ReproducePipelineSmoke
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/reproduce/test_smoke.sh $<TARGET_FILE:dragsim> ${CMAKE_SOURCE_DIR})
set_tests_properties(ReproducePipelineSmoke PROPERTIES TIMEOUT 600)
if(DRAGSIM_PYTHON)
  # The issue's own check: `PYTHONPATH=build/python python3 -c 'import dragsim'` with whatever
  # python3 the PATH gives (here a pyenv 3.11 without numpy, which borrows Debian's copies).
  add_test(NAME PythonModuleImportsWithPathPython3
           COMMAND sh -c "python3 -c 'import dragsim; print(dragsim.__version__)'")
  set_tests_properties(PythonModuleImportsWithPathPython3 PROPERTIES ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python"
                       PASS_REGULAR_EXPRESSION "^${PROJECT_VERSION}")
endif()

# The vector loops are bitwise the scalar ones only without fused multiply-adds (they round
# once where a multiply and an add round twice): none may appear anywhere in the engine.
add_test(NAME EngineHasNoFusedMultiplyAdd
         COMMAND sh -c "objdump -d '$<TARGET_FILE:dragsim_engine>' | grep -Ec '[[:space:]]vfn?m(add|sub)' ; exit 0")
set_tests_properties(EngineHasNoFusedMultiplyAdd PROPERTIES PASS_REGULAR_EXPRESSION "^0\n")
