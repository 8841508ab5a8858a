# libposevote_core: the torch-free framework (util → geometry → config → plugin → io → render →
# eval → pipeline). libposevote_nn (torch side) is built only with POSEVOTE_WITH_TORCH.
file(GLOB POSEVOTE_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/src/util/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/src/geometry/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/src/config/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/src/plugin/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/src/io/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/src/render/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/src/eval/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/src/pipeline/*.cc)

add_library(posevote_core SHARED ${POSEVOTE_CORE_SOURCES})
posevote_warnings(posevote_core)
target_include_directories(posevote_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(posevote_core
  PUBLIC Eigen3::Eigen opencv_core
  PRIVATE yaml-cpp ${CMAKE_DL_LIBS} OpenMP::OpenMP_CXX nanoflann::nanoflann opencv_imgproc opencv_imgcodecs
    # io: PLY decoding (PCL) and the BOP JSON files; geometry: PCL integral-image normals.
    pcl_io pcl_common pcl_features nlohmann_json::nlohmann_json ZLIB::ZLIB)
# The normals port is bit-exact to the reference and the kNN ties are exact only without FMA
# contraction (a no-op on baseline x86-64; it keeps them exact if someone adds -march flags).
set_source_files_properties(src/geometry/normals.cc src/geometry/pyramid.cc
  PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
# A missing definition is a link error here, not a surprise in whatever links core later.
# (Not in the fuzz build: clang links the sanitizer runtimes into executables only.)
if(NOT POSEVOTE_FUZZ)
  target_link_options(posevote_core PRIVATE -Wl,--no-undefined)
endif()
target_compile_definitions(posevote_core PRIVATE
  POSEVOTE_VERSION="${PROJECT_VERSION}"
  POSEVOTE_BUILD_PLUGIN_DIR="${POSEVOTE_BUILD_PLUGIN_DIR}"
  POSEVOTE_INSTALL_PLUGIN_DIR="${POSEVOTE_INSTALL_PLUGIN_DIR}")
install(TARGETS posevote_core LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/posevote DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
  PATTERN "nn" EXCLUDE)

if(POSEVOTE_WITH_TORCH)
  # Torch lives only here and in the learned plugin families. Keep the TU count small: each
  # TU that includes torch costs ~10-14 s to compile.
  file(GLOB POSEVOTE_NN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/nn/*.cc)
  add_library(posevote_nn SHARED ${POSEVOTE_NN_SOURCES})
  posevote_warnings(posevote_nn)
  target_link_libraries(posevote_nn PUBLIC posevote_core "${TORCH_LIBRARIES}"
    PRIVATE nlohmann_json::nlohmann_json opencv_imgproc)
  install(TARGETS posevote_nn LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
endif()
