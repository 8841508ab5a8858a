# posevote_fuzz_entries: the parser entry points (entries.h), linked by the libFuzzer targets and
# by tests/fuzz_regressions. The config and plugin_search_path entries load the build tree's
# plugin libraries: their executables depend on POSEVOTE_FUZZ_PLUGINS being built (the other
# targets need only core, so they build first).
add_library(posevote_fuzz_entries STATIC entries.cc)
posevote_warnings(posevote_fuzz_entries)
target_include_directories(posevote_fuzz_entries PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(posevote_fuzz_entries PUBLIC posevote_core)
get_property(POSEVOTE_FUZZ_PLUGINS GLOBAL PROPERTY POSEVOTE_PLUGIN_TARGETS)
set(POSEVOTE_FUZZ_PLUGINS ${POSEVOTE_FUZZ_PLUGINS} PARENT_SCOPE)

if(POSEVOTE_FUZZ)
  # One target per entry: fuzz_<name>, run by scripts/fuzz.sh on fuzz/corpus/<name>.
  set(POSEVOTE_FUZZ_TARGETS yaml config bop_camera bop_scene_camera bop_scene_gt bop_scene_gt_info
    bop_models_info bop_targets ply results keypoints_json keypoints_text plugin_search_path torch_file npz)
  foreach(name ${POSEVOTE_FUZZ_TARGETS})
    add_executable(fuzz_${name} target.cc)
    posevote_warnings(fuzz_${name})
    target_compile_definitions(fuzz_${name} PRIVATE POSEVOTE_FUZZ_ENTRY="${name}")
    target_link_libraries(fuzz_${name} PRIVATE posevote_fuzz_entries)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    if(name MATCHES "^(config|plugin_search_path)$" AND POSEVOTE_FUZZ_PLUGINS)
      add_dependencies(fuzz_${name} ${POSEVOTE_FUZZ_PLUGINS})
    endif()
  endforeach()
  add_custom_target(fuzz_targets)
  foreach(name ${POSEVOTE_FUZZ_TARGETS})
    add_dependencies(fuzz_targets fuzz_${name})
  endforeach()
endif()
