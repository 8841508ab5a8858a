# End-to-end tests of the posevote command line: the real binary, the real plugin libraries.
posevote_add_test(NAME cli_test SOURCES cli_test.cc
  LIBS nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc PLUGINS)
add_dependencies(cli_test posevote)
target_compile_definitions(cli_test PRIVATE POSEVOTE_EXE="$<TARGET_FILE:posevote>")
if(POSEVOTE_WITH_TORCH)
  target_compile_definitions(cli_test PRIVATE POSEVOTE_WITH_TORCH=1)
endif()
