# The posevote command line.
add_executable(posevote main.cc cli_util.cc experiment.cc overlay.cc cmd_config.cc cmd_doctor.cc cmd_vote_bench.cc cmd_synth.cc cmd_model.cc cmd_eval.cc cmd_run.cc cmd_weights.cc cmd_demo.cc torch_loader.cc)
posevote_warnings(posevote)
target_include_directories(posevote PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(posevote PRIVATE posevote_core posevote_preinit CLI11::CLI11 nlohmann_json::nlohmann_json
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
  # torch itself is not linked: the commands that need it (train, weights import, doctor's torch
  # half, distributed eval) live in libposevote_cli_torch.so, which the executable opens with
  # dlopen when such a command runs (torch_commands.h), so the others start in a third of the time.
  # As a link option it comes before every object and library on the link line, so it stays the
  # first NEEDED whatever the libraries above are.
  target_link_options(posevote PRIVATE "SHELL:-Wl,--no-as-needed ${POSEVOTE_OPENBLAS_LIBRARY} -Wl,--as-needed")
  target_link_libraries(posevote PRIVATE ${CMAKE_DL_LIBS})
  target_sources(posevote PRIVATE cmd_train.cc)
  target_compile_definitions(posevote PRIVATE POSEVOTE_WITH_TORCH=1)
  # The library resolves the executable's posevote::apps functions (Plugins(), ...) from it.
  target_link_options(posevote PRIVATE -Wl,--dynamic-list=${CMAKE_CURRENT_SOURCE_DIR}/posevote.dynamic-list)
  set_property(TARGET posevote APPEND PROPERTY LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/posevote.dynamic-list)

  # libposevote_cli_torch.so sits in LIBDIR/posevote (beside the plugin folder), found from the
  # executable's folder by the same relative path in the build tree and in an install.
  get_filename_component(POSEVOTE_CLI_TORCH_INSTALL_DIR ${POSEVOTE_INSTALL_PLUGIN_DIR} DIRECTORY)
  file(RELATIVE_PATH POSEVOTE_CLI_TORCH_RELATIVE_DIR ${CMAKE_INSTALL_FULL_BINDIR} ${POSEVOTE_CLI_TORCH_INSTALL_DIR})
  get_filename_component(POSEVOTE_CLI_TORCH_BUILD_DIR ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/${POSEVOTE_CLI_TORCH_RELATIVE_DIR} ABSOLUTE)
  add_library(posevote_cli_torch MODULE torch_commands.cc torch_train.cc)
  posevote_warnings(posevote_cli_torch)
  target_include_directories(posevote_cli_torch PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(posevote_cli_torch PRIVATE posevote_nn posevote_core nlohmann_json::nlohmann_json
    opencv_imgproc opencv_imgcodecs)
  target_compile_definitions(posevote_cli_torch PRIVATE POSEVOTE_WITH_TORCH=1)
  set_target_properties(posevote_cli_torch PROPERTIES
    LIBRARY_OUTPUT_DIRECTORY ${POSEVOTE_CLI_TORCH_BUILD_DIR}
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON)
  target_compile_definitions(posevote PRIVATE
    POSEVOTE_CLI_TORCH_RELATIVE_PATH="${POSEVOTE_CLI_TORCH_RELATIVE_DIR}/$<TARGET_FILE_NAME:posevote_cli_torch>")
  add_dependencies(posevote posevote_cli_torch)
  install(TARGETS posevote_cli_torch LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/posevote)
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
