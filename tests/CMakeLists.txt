# posevote_add_test(NAME name SOURCES ... [LIBS ...] [PLUGINS]): one GoogleTest binary, one CTest
# entry. PLUGINS: the test loads the build tree's plugin libraries, so it depends on all of them.
# A binary per module keeps process start-up cheap (torch-linked binaries cost ~0.5 s each).
function(posevote_add_test)
  cmake_parse_arguments(T "PLUGINS" "NAME" "SOURCES;LIBS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  posevote_warnings(${T_NAME})
  if(POSEVOTE_TEST_O1)
    # The test sources only (the code under test is in the libraries, compiled at the build
    # type's level): -O1 compiles them 19-27 % faster than -O3 (docs/reliability.md, "CI cost").
    # Later flags win, so this overrides CMAKE_CXX_FLAGS_RELEASE's -O3 for these sources alone.
    target_compile_options(${T_NAME} PRIVATE $<$<CONFIG:Release,RelWithDebInfo>:-O1>)
  endif()
  target_link_libraries(${T_NAME} PRIVATE posevote_core posevote_preinit GTest::gtest GTest::gtest_main ${T_LIBS})
  target_compile_definitions(${T_NAME} PRIVATE
    POSEVOTE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    POSEVOTE_BINARY_DIR="${PROJECT_BINARY_DIR}"
    POSEVOTE_BUILD_PLUGIN_DIR="${POSEVOTE_BUILD_PLUGIN_DIR}")
  add_test(NAME ${T_NAME} COMMAND ${T_NAME} --gtest_brief=1)
  # The thread policy's load-time defaults already in the environment (util/thread_policy.h), so
  # that no binary starts itself a second time to add them; the doctor test unsets them.
  set_tests_properties(${T_NAME} PROPERTIES ENVIRONMENT
    "POSEVOTE_PLUGIN_PATH=;OMP_WAIT_POLICY=PASSIVE;OPENBLAS_THREAD_TIMEOUT=20;POSEVOTE_LOAD_TIME_DEFAULTS=OMP_WAIT_POLICY,OPENBLAS_THREAD_TIMEOUT")
  if(T_PLUGINS)
    get_property(plugin_targets GLOBAL PROPERTY POSEVOTE_PLUGIN_TARGETS)
    if(plugin_targets)
      add_dependencies(${T_NAME} ${plugin_targets})
    endif()
  endif()
endfunction()

# Each folder under tests/ with a CMakeLists.txt holds the tests of one module or family.
file(GLOB POSEVOTE_TEST_DIRS LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
list(SORT POSEVOTE_TEST_DIRS)
foreach(dir ${POSEVOTE_TEST_DIRS})
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
