# The posevote command line.
add_executable(posevote main.cc cli_util.cc experiment.cc overlay.cc cmd_config.cc cmd_doctor.cc cmd_vote_bench.cc cmd_synth.cc cmd_model.cc cmd_eval.cc cmd_run.cc cmd_weights.cc cmd_demo.cc)
posevote_warnings(posevote)
target_include_directories(posevote PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(posevote PRIVATE posevote_core CLI11::CLI11 nlohmann_json::nlohmann_json
  opencv_imgproc opencv_imgcodecs)
target_compile_definitions(posevote PRIVATE
  POSEVOTE_VERSION="${PROJECT_VERSION}"
  POSEVOTE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  POSEVOTE_PCL_VERSION="${PCL_VERSION}"
  POSEVOTE_CERES_VERSION="${Ceres_VERSION}"
  POSEVOTE_YAML_CPP_VERSION="${yaml-cpp_VERSION}"
  POSEVOTE_OPENCV_VERSION="${OpenCV_VERSION}")
if(POSEVOTE_WITH_TORCH)
  # BLAS trap (docs/blas.md): libceres NEEDs ATLAS, and torch's sgemm_ binds to whichever BLAS
  # comes first in the process's global scope. Linking OpenBLAS as the executable's first
  # NEEDED library makes every sgemm_ in the process (torch's included) resolve to OpenBLAS.
  find_library(POSEVOTE_OPENBLAS_LIBRARY NAMES openblas
    PATHS /usr/lib/x86_64-linux-gnu/openblas-pthread NO_DEFAULT_PATH)
  if(NOT POSEVOTE_OPENBLAS_LIBRARY)
    message(FATAL_ERROR "OpenBLAS not found: run scripts/install-deps.sh (package libopenblas-dev)")
  endif()
  target_link_libraries(posevote PRIVATE -Wl,--no-as-needed ${POSEVOTE_OPENBLAS_LIBRARY} -Wl,--as-needed posevote_nn)
  target_sources(posevote PRIVATE cmd_train.cc)
  target_compile_definitions(posevote PRIVATE POSEVOTE_WITH_TORCH=1)
endif()
# The demo runs the shipped DFTr-tiny (torch builds; `--predictor oracle` everywhere): its config
# is configs/dftr-tiny.yaml, embedded here.
file(READ ${PROJECT_SOURCE_DIR}/configs/dftr-tiny.yaml POSEVOTE_DEMO_CONFIG)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/configs/dftr-tiny.yaml)
configure_file(demo_config.h.in ${CMAKE_CURRENT_BINARY_DIR}/demo_config.h @ONLY)
target_include_directories(posevote PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
install(TARGETS posevote RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The plugin manifest writer (plugin/manifest.h), run on each plugin library right after it is
# linked and again on the installed copy (cmake/PosevotePlugin.cmake).
add_executable(posevote_plugin_manifest plugin_manifest.cc)
posevote_warnings(posevote_plugin_manifest)
target_link_libraries(posevote_plugin_manifest PRIVATE posevote_core)
