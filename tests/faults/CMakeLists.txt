# Fault injection on the posevote command line (docs/reliability.md, "Signals and write
# failures"): SIGINT/SIGTERM at several points of synth and eval, a file size limit in the
# child, two synth writers on one folder. The real binary, the real
# plugins; afterwards no file is truncated and every refusal has its documented status.
posevote_add_test(NAME faults_test SOURCES faults_test.cc
  LIBS nlohmann_json::nlohmann_json opencv_imgcodecs PLUGINS)
add_dependencies(faults_test posevote)
target_compile_definitions(faults_test PRIVATE POSEVOTE_EXE="$<TARGET_FILE:posevote>")
