# Precompiled headers (POSEVOTE_PCH): the standard library, Eigen and OpenCV's core are parsed
# once per target instead of once per translation unit. Measured on one TU (docs/reliability.md,
# "CI cost"): parsing those headers alone is ~10 CPU-s of gcc 12 on this machine, about half of a
# typical TU's compile, so a fresh build (CI has no cache) spends most of its time re-parsing them.
#
# POSEVOTE_PCH: ON, OFF, or AUTO (the default): ON unless ccache is the compiler launcher (a
# precompiled header makes ccache run the compiler uncached unless its sloppiness settings allow
# PCH; a ccache-primed developer build is faster without) or POSEVOTE_FUZZ (clang tree).
# Applied by posevote_apply_pch() at the end of the top-level CMakeLists.txt to every target of
# the project with at least two C++ sources that links posevote_core (so Eigen's and OpenCV's
# include directories are on its path) and not LibTorch; test targets also get <gtest/gtest.h>. A TU whose flags
# differ from its target's (the -ffp-contract=off sources) cannot use the .gch and gcc quietly
# parses the headers as text instead: same result, no speed-up.
set(POSEVOTE_PCH OFF CACHE STRING "Precompiled headers: ON, OFF or AUTO (ON without ccache and fuzzing)")
set_property(CACHE POSEVOTE_PCH PROPERTY STRINGS AUTO ON OFF)

set(POSEVOTE_PCH_HEADERS
  <algorithm> <array> <cmath> <cstdint> <cstring> <filesystem> <functional> <map> <memory>
  <optional> <sstream> <string> <string_view> <unordered_map> <utility> <variant> <vector>
  <Eigen/Core> <Eigen/Geometry> <opencv2/core.hpp>)

function(_posevote_collect_targets dir out)
  get_property(targets DIRECTORY ${dir} PROPERTY BUILDSYSTEM_TARGETS)
  get_property(subdirs DIRECTORY ${dir} PROPERTY SUBDIRECTORIES)
  foreach(sub ${subdirs})
    _posevote_collect_targets(${sub} sub_targets)
    list(APPEND targets ${sub_targets})
  endforeach()
  set(${out} ${targets} PARENT_SCOPE)
endfunction()

function(posevote_apply_pch)
  set(enabled ${POSEVOTE_PCH})
  if(enabled STREQUAL "AUTO")
    set(enabled ON)
    if(POSEVOTE_FUZZ OR CMAKE_CXX_COMPILER_LAUNCHER MATCHES "ccache")
      set(enabled OFF)
    endif()
  endif()
  if(NOT enabled)
    message(STATUS "posevote: precompiled headers off (POSEVOTE_PCH=${POSEVOTE_PCH})")
    return()
  endif()
  _posevote_collect_targets(${PROJECT_SOURCE_DIR} targets)
  set(applied "")
  foreach(target ${targets})
    get_target_property(type ${target} TYPE)
    if(NOT type MATCHES "^(EXECUTABLE|STATIC_LIBRARY|SHARED_LIBRARY|MODULE_LIBRARY|OBJECT_LIBRARY)$")
      continue()
    endif()
    get_target_property(sources ${target} SOURCES)
    list(FILTER sources INCLUDE REGEX "\\.(cc|cpp|cxx)$")
    list(LENGTH sources num_sources)
    if(num_sources LESS 2)
      continue()
    endif()
    get_target_property(libs ${target} LINK_LIBRARIES)
    if(NOT target STREQUAL "posevote_core" AND NOT "${libs}" MATCHES "posevote_core|posevote_nn|posevote_fuzz_entries|_impl")
      continue()
    endif()
    # The LibTorch targets keep plain compiles: only the torch-free targets are checked with
    # precompiled headers (the ASan tree builds every one of them).
    if("${libs}" MATCHES "[Tt]orch|posevote_nn|posevote_(backbones|fusion|heads|learned)")
      continue()
    endif()
    set(headers ${POSEVOTE_PCH_HEADERS})
    if("${libs}" MATCHES "GTest::")
      list(APPEND headers <gtest/gtest.h>)
    endif()
    target_precompile_headers(${target} PRIVATE ${headers})  # every source is C++ (no .c files)
    list(APPEND applied ${target})
  endforeach()
  list(LENGTH applied num_applied)
  message(STATUS "posevote: precompiled headers for ${num_applied} targets")
endfunction()
