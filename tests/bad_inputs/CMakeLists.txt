# bad_inputs_test: the catalogue of malformed inputs (docs/reliability.md), through the real readers,
# the build tree's plugins and the composed pipeline. bad_weights_test: the weights-file cases
# (torch only, the one TU that includes torch).
posevote_add_test(NAME bad_inputs_test SOURCES bad_inputs_test.cc
  LIBS nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc)
target_include_directories(bad_inputs_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
get_property(bad_inputs_plugins GLOBAL PROPERTY POSEVOTE_PLUGIN_TARGETS)
if(bad_inputs_plugins)
  add_dependencies(bad_inputs_test ${bad_inputs_plugins})
endif()
if(POSEVOTE_WITH_TORCH)
  posevote_add_test(NAME bad_weights_test SOURCES bad_weights_test.cc LIBS posevote_nn PLUGINS)
endif()
