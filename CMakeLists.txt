cmake_minimum_required(VERSION 3.22)
# C is enabled because PCL's config may look for MPI's C component through VTK.
project(posevote VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(POSEVOTE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(POSEVOTE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(POSEVOTE_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(POSEVOTE_UNITY_BUILD "Compile each target's sources in unity batches of 8 (faster full builds)" ON)
option(POSEVOTE_TSAN "Build with ThreadSanitizer" OFF)
option(POSEVOTE_TEST_O1 "Compile the test sources (not the code under test) at -O1 in Release trees: faster CI builds" ON)
option(POSEVOTE_FUZZ "Build the libFuzzer targets under fuzz/ (clang; ASan + UBSan everywhere)" OFF)
option(POSEVOTE_WITH_TORCH "Build the LibTorch parts (nn library, learned plugins, doctor's torch report)" ON)
# The Python package (python/, docs/python.md): on by default when Debian's python3-dev and
# pybind11-dev are found. Off in sanitizer and fuzz trees (an instrumented module cannot load
# into an uninstrumented python3).
option(POSEVOTE_PYTHON "Build the posevote Python extension module (pybind11)" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(PosevoteWarnings)
include(PosevoteSanitizers)
include(PosevoteFuzz)
include(PosevotePlugin)
include(GNUInstallDirs)

# Plugins and libraries land in fixed folders of the build tree so the loader's
# build-tree search path is known at compile time.
set(POSEVOTE_BUILD_PLUGIN_DIR ${CMAKE_BINARY_DIR}/lib/posevote/plugins)
set(POSEVOTE_INSTALL_PLUGIN_DIR ${CMAKE_INSTALL_FULL_LIBDIR}/posevote/plugins)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_BUILD_RPATH ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_INSTALL_RPATH ${CMAKE_INSTALL_FULL_LIBDIR})

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(yaml-cpp 0.7 REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nanoflann REQUIRED)
find_package(Ceres 2.1 REQUIRED)
find_package(OpenMP REQUIRED)
# zlib: deflated members of torch.save zip archives (io/torch_file).
find_package(ZLIB REQUIRED)
# PCL's optional VTK/OpenNI support is not used; disabling it keeps VTK and Qt off link lines.
set(CMAKE_DISABLE_FIND_PACKAGE_VTK ON)
set(CMAKE_DISABLE_FIND_PACKAGE_OpenNI ON)
set(CMAKE_DISABLE_FIND_PACKAGE_OpenNI2 ON)
find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search features registration io)
if(POSEVOTE_WITH_TORCH)
  find_package(Torch REQUIRED)
endif()

# Unity builds: up to 8 of a target's sources compiled as one translation unit. The heavy headers
# (Eigen, OpenCV, PCL, Ceres, nlohmann-json, GoogleTest, LibTorch) are then parsed and their common
# templates instantiated once per batch instead of once per file (docs/reliability.md, "CI cost").
# File-local names (anonymous namespaces, statics) are therefore kept distinct within a target.
if(POSEVOTE_UNITY_BUILD)
  set(CMAKE_UNITY_BUILD ON)
  set(CMAKE_UNITY_BUILD_BATCH_SIZE 8)
endif()

add_subdirectory(core)
add_subdirectory(plugins)
# The worked plugin example of docs/plugins.md, built like a plugin but not installed.
add_subdirectory(examples/plugins)
add_subdirectory(apps)
# What `posevote demo` needs (scripts/demo.sh builds only this): the executable and every plugin.
get_property(POSEVOTE_ALL_PLUGIN_TARGETS GLOBAL PROPERTY POSEVOTE_PLUGIN_TARGETS)
add_custom_target(posevote_demo_targets DEPENDS posevote ${POSEVOTE_ALL_PLUGIN_TARGETS})
if(POSEVOTE_PYTHON AND NOT POSEVOTE_SANITIZE AND NOT POSEVOTE_TSAN AND NOT POSEVOTE_FUZZ)
  # Debian's python3 (with python3-numpy), not whatever python3 comes first on PATH.
  if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 3.9 COMPONENTS Interpreter Development.Module QUIET)
  if(Python3_FOUND)
    find_package(pybind11 2.6 CONFIG QUIET)
  endif()
  if(Python3_FOUND AND pybind11_FOUND)
    if(POSEVOTE_BUILD_TESTS)
      enable_testing()
    endif()
    add_subdirectory(python)
  else()
    message(STATUS "posevote: Python package not built (needs python3-dev and pybind11-dev)")
  endif()
endif()
# fuzz/: the parser entry points (also used by tests/fuzz_regressions) and, with POSEVOTE_FUZZ,
# the libFuzzer targets.
if(POSEVOTE_FUZZ OR POSEVOTE_BUILD_TESTS)
  add_subdirectory(fuzz)
endif()

if(POSEVOTE_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(POSEVOTE_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(benchmarks)
endif()
