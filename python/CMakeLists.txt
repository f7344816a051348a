# The Python module `dragsim` (pybind11, Debian's pybind11-dev), built into
# BUILD/python/dragsim/: the package's Python files are copied there and the compiled half is
# dragsim/_core. Use it with PYTHONPATH=BUILD/python and Debian's /usr/bin/python3.
set(DRAGSIM_PYTHON_DIR ${CMAKE_BINARY_DIR}/python/dragsim)
pybind11_add_module(dragsim_python MODULE NO_EXTRAS module.cpp)
set_target_properties(dragsim_python PROPERTIES OUTPUT_NAME _core LIBRARY_OUTPUT_DIRECTORY ${DRAGSIM_PYTHON_DIR})
target_compile_definitions(dragsim_python PRIVATE DRAGSIM_VERSION="${PROJECT_VERSION}")
target_link_libraries(dragsim_python PRIVATE dragsim_app)
# The package's Python half, copied at every build (a stale copy would hide an edit).
file(GLOB DRAGSIM_PY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/dragsim/*.py)
add_custom_target(dragsim_python_files ALL
  COMMAND ${CMAKE_COMMAND} -E make_directory ${DRAGSIM_PYTHON_DIR}
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${DRAGSIM_PY_SOURCES} ${DRAGSIM_PYTHON_DIR}/
  DEPENDS ${DRAGSIM_PY_SOURCES})
add_dependencies(dragsim_python dragsim_python_files)
