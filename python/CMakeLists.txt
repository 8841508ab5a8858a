# The `posevote` Python package (docs/python.md): the pybind11 extension posevote._posevote over
# the torch-free core, plus the pure-Python modules (compat) and type stubs.
# Built into ${CMAKE_BINARY_DIR}/python/posevote, so `PYTHONPATH=BUILD/python python3 -c "import
# posevote"` works from the build tree; installed under POSEVOTE_PYTHON_INSTALL_DIR.
# The learned predictor is reached through the plugin loader (its library links LibTorch; this
# module never does).
set(POSEVOTE_PYTHON_PACKAGE_DIR ${CMAKE_BINARY_DIR}/python/posevote)

pybind11_add_module(posevote_python MODULE
  src/common.cc src/module.cc src/pipeline.cc src/data.cc)
set_target_properties(posevote_python PROPERTIES
  OUTPUT_NAME _posevote
  LIBRARY_OUTPUT_DIRECTORY ${POSEVOTE_PYTHON_PACKAGE_DIR}
  # pybind11 modules are compiled per file; unity batches would only serialise the two cores.
  UNITY_BUILD OFF
  BUILD_RPATH ${CMAKE_BINARY_DIR}/lib
  INSTALL_RPATH ${CMAKE_INSTALL_FULL_LIBDIR})
target_link_libraries(posevote_python PRIVATE posevote_core)
# Plugins must be built for the module to find them in the build tree.
get_property(posevote_plugin_targets GLOBAL PROPERTY POSEVOTE_PLUGIN_TARGETS)
if(posevote_plugin_targets)
  add_dependencies(posevote_python ${posevote_plugin_targets})
endif()

# Debian's python3 reads /usr/local/lib/python3.X/dist-packages (prefix /usr/local) and
# /usr/lib/python3/dist-packages (prefix /usr).
if(NOT POSEVOTE_PYTHON_INSTALL_DIR)
  set(POSEVOTE_PYTHON_INSTALL_DIR
    ${CMAKE_INSTALL_LIBDIR}/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages)
  if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
    set(POSEVOTE_PYTHON_INSTALL_DIR lib/python3/dist-packages)
  endif()
endif()
# The pure-Python part is copied next to the extension (re-copied when a file changes).
file(GLOB_RECURSE POSEVOTE_PYTHON_SOURCES CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/posevote
  ${CMAKE_CURRENT_SOURCE_DIR}/posevote/*.py ${CMAKE_CURRENT_SOURCE_DIR}/posevote/*.pyi
  ${CMAKE_CURRENT_SOURCE_DIR}/posevote/py.typed)
set(posevote_python_copied)
foreach(name ${POSEVOTE_PYTHON_SOURCES})
  set(source ${CMAKE_CURRENT_SOURCE_DIR}/posevote/${name})
  add_custom_command(OUTPUT ${POSEVOTE_PYTHON_PACKAGE_DIR}/${name}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${source} ${POSEVOTE_PYTHON_PACKAGE_DIR}/${name}
    DEPENDS ${source} VERBATIM)
  list(APPEND posevote_python_copied ${POSEVOTE_PYTHON_PACKAGE_DIR}/${name})
  get_filename_component(subdir ${name} DIRECTORY)
  install(FILES ${source} DESTINATION ${POSEVOTE_PYTHON_INSTALL_DIR}/posevote/${subdir})
endforeach()
add_custom_target(posevote_python_files ALL DEPENDS ${posevote_python_copied})
add_dependencies(posevote_python posevote_python_files)

install(TARGETS posevote_python LIBRARY DESTINATION ${POSEVOTE_PYTHON_INSTALL_DIR}/posevote)

if(POSEVOTE_BUILD_TESTS)
  # tests/python (pytest): the README's `ctest` runs them. They need the posevote executable for
  # `posevote synth` / `posevote eval` (found through POSEVOTE_BIN).
  add_test(NAME python_tests
    COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/python
    WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(python_tests PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;POSEVOTE_PLUGIN_PATH=;POSEVOTE_BIN=${CMAKE_BINARY_DIR}/bin/posevote;POSEVOTE_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endif()
