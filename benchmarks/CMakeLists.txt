# Google Benchmark programs, one per module or plugin family: benchmarks/<module>_benchmark.cc.
# Run: build/bin/<module>_benchmark (the README's benchmark section has the exact commands).
function(posevote_add_benchmark)
  cmake_parse_arguments(B "" "NAME" "SOURCES;LIBS" ${ARGN})
  add_executable(${B_NAME} ${B_SOURCES})
  posevote_warnings(${B_NAME})
  target_link_libraries(${B_NAME} PRIVATE posevote_core benchmark::benchmark benchmark::benchmark_main ${B_LIBS})
endfunction()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/config_benchmark.cc)
  posevote_add_benchmark(NAME config_benchmark SOURCES config_benchmark.cc)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/voting_benchmark.cc)
  posevote_add_benchmark(NAME voting_benchmark SOURCES voting_benchmark.cc LIBS posevote_voting_impl)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/solvers_benchmark.cc)
  posevote_add_benchmark(NAME solvers_benchmark SOURCES solvers_benchmark.cc LIBS posevote_solvers_impl)
endif()
