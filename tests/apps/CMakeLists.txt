# End-to-end tests of the posevote command line: the real binary, the real plugin libraries.
posevote_add_test(NAME cli_test SOURCES cli_test.cc
  LIBS nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc PLUGINS)
add_dependencies(cli_test posevote)
target_compile_definitions(cli_test PRIVATE POSEVOTE_EXE="$<TARGET_FILE:posevote>"
  # tests/plugin's fixture libraries: alpha (and its manifest) and exit42 (its constructor calls _exit(42)).
  POSEVOTE_FIXTURE_ALPHA="$<TARGET_FILE:posevote_test_fixture_alpha>"
  POSEVOTE_FIXTURE_ALPHA_MANIFEST="$<TARGET_FILE_DIR:posevote_test_fixture_alpha>/libposevote_alpha.manifest.yaml"
  POSEVOTE_FIXTURE_EXIT42="$<TARGET_FILE:posevote_test_fixture_exit42>")
add_dependencies(cli_test posevote_test_fixture_alpha posevote_test_fixture_exit42)
if(POSEVOTE_WITH_TORCH)
  target_compile_definitions(cli_test PRIVATE POSEVOTE_WITH_TORCH=1)
endif()

# The custom-object path (docs/datasets.md): model check, synth --models --objects, dataset
# add-object, eval and vote-bench on the result; PLY files written by tests/io/make_model_plys.py.
posevote_add_test(NAME custom_objects_test SOURCES custom_objects_test.cc LIBS nlohmann_json::nlohmann_json PLUGINS)
add_dependencies(custom_objects_test posevote)
target_compile_definitions(custom_objects_test PRIVATE POSEVOTE_EXE="$<TARGET_FILE:posevote>")
if(POSEVOTE_WITH_TORCH)
  target_compile_definitions(custom_objects_test PRIVATE POSEVOTE_WITH_TORCH=1)
endif()
