# posevote_plugin_module_options(target)
#
# The compile and link settings every plugin MODULE library needs: the project's warnings,
# hidden visibility, and a version script (cmake/plugin.map) that leaves only the two C entry
# points (posevote_plugin_abi, posevote_plugin_register) exported. Used by
# posevote_add_plugin_library and by test fixture libraries that must be built the same way
# but land outside the real plugin folder.
function(posevote_plugin_module_options target)
  posevote_warnings(${target})
  set_target_properties(${target} PROPERTIES
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON
    LINK_DEPENDS ${PROJECT_SOURCE_DIR}/cmake/plugin.map)
  target_link_options(${target} PRIVATE -Wl,--version-script=${PROJECT_SOURCE_DIR}/cmake/plugin.map)
  # clang links the sanitizer runtimes into executables only, so the fuzz build allows undefined
  # sanitizer symbols in libraries.
  if(NOT POSEVOTE_FUZZ)
    target_link_options(${target} PRIVATE -Wl,--no-undefined)
  endif()
endfunction()

# posevote_plugin_manifest(target)
#
# Writes libposevote_<name>.manifest.yaml beside the MODULE library `target` each time it is
# linked: posevote_plugin_manifest (apps/plugin_manifest.cc) opens the library just built (the
# build's own file) and writes its registration (keys, descriptions, param schemas), its ABI
# record and its SHA-256. The loader's search path reads manifests only and opens a library
# when a plugin of it is first created, after checking the hash (docs/plugins.md, "Manifests").
function(posevote_plugin_manifest target)
  add_dependencies(${target} posevote_plugin_manifest)
  add_custom_command(TARGET ${target} POST_BUILD
    COMMAND posevote_plugin_manifest $<TARGET_FILE:${target}>
            $<TARGET_FILE_DIR:${target}>/$<TARGET_FILE_PREFIX:${target}>$<TARGET_FILE_BASE_NAME:${target}>.manifest.yaml
    COMMENT "Writing the manifest of $<TARGET_FILE_NAME:${target}>"
    VERBATIM)
endfunction()

# posevote_add_plugin_library(NAME family ENTRY entry.cc SOURCES ... [LIBS ...])
#
# Builds plugins/<family> twice from the same sources:
#  - posevote_<family>_impl: a static library of the plugin code, for tests and static builds
#    that call the family's register function directly (no dlopen);
#  - posevote_<family>: the MODULE library libposevote_<family>.so in the build tree's plugin
#    folder, which adds ENTRY (the POSEVOTE_PLUGIN_LIBRARY line). Everything but the two C entry
#    points is hidden, enforced by a version script.
function(posevote_add_plugin_library)
  cmake_parse_arguments(P "" "NAME;ENTRY" "SOURCES;LIBS" ${ARGN})
  set(impl posevote_${P_NAME}_impl)
  add_library(${impl} STATIC ${P_SOURCES})
  posevote_warnings(${impl})
  target_link_libraries(${impl} PUBLIC posevote_core ${P_LIBS})
  target_include_directories(${impl} PUBLIC ${PROJECT_SOURCE_DIR}/plugins)
  set_target_properties(${impl} PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)

  set(target posevote_${P_NAME})
  add_library(${target} MODULE ${P_ENTRY})
  posevote_plugin_module_options(${target})
  target_link_libraries(${target} PRIVATE ${impl})
  set_target_properties(${target} PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${POSEVOTE_BUILD_PLUGIN_DIR})
  posevote_plugin_manifest(${target})
  install(TARGETS ${target} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/posevote/plugins)
  # The manifest beside the installed library, its hash updated to the installed file (install
  # rewrites the RPATH, --strip strips it); nothing is opened.
  set(manifest libposevote_${P_NAME}.manifest.yaml)
  install(FILES ${POSEVOTE_BUILD_PLUGIN_DIR}/${manifest} DESTINATION ${CMAKE_INSTALL_LIBDIR}/posevote/plugins)
  install(CODE "
    set(plugin_dir \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_LIBDIR}/posevote/plugins\")
    execute_process(COMMAND \"$<TARGET_FILE:posevote_plugin_manifest>\" --rehash
                            \"\${plugin_dir}/${manifest}\" \"\${plugin_dir}/libposevote_${P_NAME}.so\"
                    RESULT_VARIABLE rehashed)
    if(NOT rehashed EQUAL 0)
      message(FATAL_ERROR \"posevote_plugin_manifest --rehash failed for \${plugin_dir}/${manifest}\")
    endif()")
  set_property(GLOBAL APPEND PROPERTY POSEVOTE_PLUGIN_TARGETS ${target})
endfunction()
