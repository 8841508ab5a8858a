# plugin_test: the registry/loader boundary, through real dlopen of real libraries.
#
# The fixture libraries (one good, the others broken on purpose) are MODULE libraries built
# with the same settings as real plugins (posevote_plugin_module_options) but written to a
# folder of their own, so they never land in POSEVOTE_BUILD_PLUGIN_DIR. Their paths reach the
# test as compile definitions POSEVOTE_FIXTURE_<NAME>.
set(fixture_dir ${CMAKE_CURRENT_BINARY_DIR}/fixtures)
set(fixture_targets)
set(fixture_definitions POSEVOTE_FIXTURE_DIR="${fixture_dir}")
foreach(name alpha borrower empty failing future half rawthrow throwing twin)
  set(target posevote_test_fixture_${name})
  add_library(${target} MODULE fixtures/${name}.cc)
  posevote_plugin_module_options(${target})
  target_link_libraries(${target} PRIVATE posevote_core)
  set_target_properties(${target} PROPERTIES
    OUTPUT_NAME posevote_${name}
    LIBRARY_OUTPUT_DIRECTORY ${fixture_dir})
  list(APPEND fixture_targets ${target})
  if(name STREQUAL "alpha" OR name STREQUAL "twin")
    posevote_plugin_manifest(${target})  # the loadable ones get their manifest, as real plugins do
  endif()
  string(TOUPPER ${name} upper)
  list(APPEND fixture_definitions POSEVOTE_FIXTURE_${upper}="$<TARGET_FILE:${target}>")
endforeach()
# Alpha's plugins in a library whose constructor calls _exit(42) (fixtures/exit42.cc). It has no
# manifest of its own: the tests write one (alpha's, with this file's name and hash), since
# writing it here would open it.
add_library(posevote_test_fixture_exit42 MODULE fixtures/alpha.cc fixtures/exit42.cc)
posevote_plugin_module_options(posevote_test_fixture_exit42)
target_link_libraries(posevote_test_fixture_exit42 PRIVATE posevote_core)
set_target_properties(posevote_test_fixture_exit42 PROPERTIES
  OUTPUT_NAME posevote_exit42
  LIBRARY_OUTPUT_DIRECTORY ${fixture_dir}/exit42)
list(APPEND fixture_targets posevote_test_fixture_exit42)
list(APPEND fixture_definitions POSEVOTE_FIXTURE_EXIT42="$<TARGET_FILE:posevote_test_fixture_exit42>")

# A correct entry point in a library the loader never picks up (its name does not match
# libposevote_*.so), linked into the borrower fixture as a dependency.
add_library(posevote_test_entry_provider SHARED fixtures/provider.cc)
posevote_plugin_module_options(posevote_test_entry_provider)
target_link_libraries(posevote_test_entry_provider PRIVATE posevote_core)
set_target_properties(posevote_test_entry_provider PROPERTIES
  OUTPUT_NAME fixture_entry_provider
  LIBRARY_OUTPUT_DIRECTORY ${fixture_dir})
target_link_libraries(posevote_test_fixture_borrower PRIVATE posevote_test_entry_provider)
list(APPEND fixture_definitions POSEVOTE_FIXTURE_PROVIDER="$<TARGET_FILE:posevote_test_entry_provider>")

# A text file named like a plugin library.
configure_file(fixtures/bogus.txt ${fixture_dir}/libposevote_bogus.so COPYONLY)
list(APPEND fixture_definitions POSEVOTE_FIXTURE_BOGUS="${fixture_dir}/libposevote_bogus.so")

posevote_add_test(NAME plugin_test SOURCES abi_test.cc loader_test.cc manifest_test.cc search_path_test.cc trust_test.cc)
add_dependencies(plugin_test ${fixture_targets})
target_compile_definitions(plugin_test PRIVATE ${fixture_definitions}
  POSEVOTE_INSTALL_PLUGIN_DIR="${POSEVOTE_INSTALL_PLUGIN_DIR}"
  POSEVOTE_NM="${CMAKE_NM}")
# The worked example of docs/plugins.md (examples/plugins), loaded from its own folder.
add_dependencies(plugin_test posevote_example_mine)
target_compile_definitions(plugin_test PRIVATE
  POSEVOTE_EXAMPLE_PLUGIN_DIR="$<TARGET_FILE_DIR:posevote_example_mine>")
# The real plugin libraries of this build, for the test that loads the build tree's plugin folder.
get_property(real_plugin_targets GLOBAL PROPERTY POSEVOTE_PLUGIN_TARGETS)
if(real_plugin_targets)
  add_dependencies(plugin_test ${real_plugin_targets})
endif()
