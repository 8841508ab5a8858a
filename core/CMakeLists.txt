# The core modules, lowest first: util → geometry → config → plugin → io → render → eval →
# pipeline → synth (docs/architecture.md §5); nn (LibTorch) sits on top and is built only with
# POSEVOTE_WITH_TORCH. Each torch-free module is its own OBJECT library that links only the module
# below it and compiles against a staged include root (build tree: core/layers/<module>/posevote/)
# holding links to its own and the lower modules' public headers alone, so an upward include is
# "No such file" at compile time (ctest module_include_roots proves it). Their objects form one
# shared library, libposevote_core.so; consumers outside core see every header (core/include).
set(POSEVOTE_CORE_MODULES util geometry config plugin io render eval pipeline synth)

# The external libraries each module uses: PUBLIC where its headers name them.
set(POSEVOTE_MODULE_LIBS_util PRIVATE ${CMAKE_DL_LIBS})
set(POSEVOTE_MODULE_LIBS_geometry PRIVATE nanoflann::nanoflann pcl_common pcl_features opencv_imgproc)
set(POSEVOTE_MODULE_LIBS_config PRIVATE yaml-cpp)
set(POSEVOTE_MODULE_LIBS_plugin PRIVATE ${CMAKE_DL_LIBS})
set(POSEVOTE_MODULE_LIBS_io PRIVATE pcl_io pcl_common nlohmann_json::nlohmann_json ZLIB::ZLIB opencv_imgproc
  opencv_imgcodecs)
set(POSEVOTE_MODULE_LIBS_render)
set(POSEVOTE_MODULE_LIBS_eval)
set(POSEVOTE_MODULE_LIBS_pipeline)
set(POSEVOTE_MODULE_LIBS_synth PRIVATE opencv_imgproc opencv_imgcodecs)

set(POSEVOTE_LAYER_ROOT ${CMAKE_CURRENT_BINARY_DIR}/layers)
set(below "")
set(staged "")
foreach(module IN LISTS POSEVOTE_CORE_MODULES)
  # The include root of `module`: posevote/<m> → core/include/posevote/<m> for itself and every
  # module below it (links, so a new header is seen without reconfiguring).
  list(APPEND staged ${module})
  set(root ${POSEVOTE_LAYER_ROOT}/${module})
  file(REMOVE_RECURSE ${root})
  file(MAKE_DIRECTORY ${root}/posevote)
  foreach(visible IN LISTS staged)
    file(CREATE_LINK ${CMAKE_CURRENT_SOURCE_DIR}/include/posevote/${visible} ${root}/posevote/${visible} SYMBOLIC)
  endforeach()

  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/${module}/*.cc)
  add_library(posevote_${module} OBJECT ${sources})
  posevote_warnings(posevote_${module})
  target_include_directories(posevote_${module} PRIVATE ${root})
  target_link_libraries(posevote_${module} PUBLIC Eigen3::Eigen opencv_core ${below} ${POSEVOTE_MODULE_LIBS_${module}})
  set(below posevote_${module})
endforeach()
target_compile_definitions(posevote_plugin PRIVATE
  POSEVOTE_BUILD_PLUGIN_DIR="${POSEVOTE_BUILD_PLUGIN_DIR}"
  POSEVOTE_INSTALL_PLUGIN_DIR="${POSEVOTE_INSTALL_PLUGIN_DIR}")
target_compile_definitions(posevote_synth PRIVATE POSEVOTE_VERSION="${PROJECT_VERSION}")
# The normals port is bit-exact to the reference and the kNN ties are exact only without FMA
# contraction (a no-op on baseline x86-64; it keeps them exact if someone adds -march flags).
set_source_files_properties(src/geometry/normals.cc src/geometry/pyramid.cc src/geometry/kdtree.cc
  PROPERTIES COMPILE_OPTIONS -ffp-contract=off)

add_library(posevote_core SHARED)
set_target_properties(posevote_core PROPERTIES LINKER_LANGUAGE CXX)
target_include_directories(posevote_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
list(TRANSFORM POSEVOTE_CORE_MODULES PREPEND posevote_ OUTPUT_VARIABLE module_targets)
# Directly linked OBJECT libraries put their objects into the library (their PRIVATE external
# libraries come along as link-only dependencies).
target_link_libraries(posevote_core PUBLIC Eigen3::Eigen opencv_core PRIVATE ${module_targets})
# A missing definition is a link error here, not a surprise in whatever links core later.
# (Not in the fuzz build: clang links the sanitizer runtimes into executables only.)
if(NOT POSEVOTE_FUZZ)
  target_link_options(posevote_core PRIVATE -Wl,--no-undefined)
endif()
install(TARGETS posevote_core LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
# The thread policy's load-time parts (util/thread_policy.h): an entry in the .preinit_array of
# every posevote executable that links this (the CLI, the tests, the benchmarks).
add_library(posevote_preinit OBJECT preinit/preinit_entry.cc)
posevote_warnings(posevote_preinit)
target_link_libraries(posevote_preinit PUBLIC posevote_core)
install(DIRECTORY include/posevote DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
  PATTERN "nn" EXCLUDE)

if(POSEVOTE_WITH_TORCH)
  # Torch lives only here and in the learned plugin families. Keep the TU count small: each
  # TU that includes torch costs ~10-14 s to compile. nn is the top module: it sees every header.
  file(GLOB POSEVOTE_NN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/nn/*.cc)
  add_library(posevote_nn SHARED ${POSEVOTE_NN_SOURCES})
  posevote_warnings(posevote_nn)
  target_link_libraries(posevote_nn PUBLIC posevote_core "${TORCH_LIBRARIES}"
    PRIVATE nlohmann_json::nlohmann_json opencv_imgproc)
  install(TARGETS posevote_nn LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
endif()
