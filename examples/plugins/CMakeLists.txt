# libposevote_mine.so: the worked plugin example of docs/plugins.md (voter_mine.cc), built and
# given its manifest as the shipped plugin libraries are (posevote_plugin_module_options,
# posevote_plugin_manifest), into a folder of its own so that it is not on the default search
# path and not installed. plugin_test loads it from there through the loader.
add_library(posevote_example_mine MODULE voter_mine.cc)
posevote_plugin_module_options(posevote_example_mine)
target_link_libraries(posevote_example_mine PRIVATE posevote_voting_impl)
set_target_properties(posevote_example_mine PROPERTIES
  OUTPUT_NAME posevote_mine
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
posevote_plugin_manifest(posevote_example_mine)
