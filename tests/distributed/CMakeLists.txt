# Process groups over c10d and data-parallel training (nn/distributed.h, issue 19): two-process
# runs on 127.0.0.1 that the test binary spawns of itself; each bounds itself in time.
if(POSEVOTE_WITH_TORCH)
  posevote_add_test(NAME distributed_test SOURCES distributed_test.cc LIBS posevote_nn)
  set_tests_properties(distributed_test PROPERTIES TIMEOUT 180)
endif()

# eval --shard / --merge (any build) and eval over a process group (torch builds) on the real
# command line, against the one-process run.
posevote_add_test(NAME scale_out_cli_test SOURCES scale_out_cli_test.cc LIBS nlohmann_json::nlohmann_json PLUGINS)
add_dependencies(scale_out_cli_test posevote)
target_compile_definitions(scale_out_cli_test PRIVATE POSEVOTE_EXE="$<TARGET_FILE:posevote>")
if(POSEVOTE_WITH_TORCH)
  target_compile_definitions(scale_out_cli_test PRIVATE POSEVOTE_WITH_TORCH=1)
  target_link_libraries(scale_out_cli_test PRIVATE posevote_nn)  # nn::FreeLoopbackPort
endif()
set_tests_properties(scale_out_cli_test PROPERTIES TIMEOUT 300)
