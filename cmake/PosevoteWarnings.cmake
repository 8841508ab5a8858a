# posevote_warnings(target): the project's warning set, applied to its own targets only.
function(posevote_warnings target)
  set(gnu $<CXX_COMPILER_ID:GNU>)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic
    $<${gnu}:-Wshadow=local>  # GCC only; clang has no "local" level
    -Wnon-virtual-dtor -Woverloaded-virtual
    # GCC 12 false positive on "literal" + std::string&& (GCC bug 105329); clang has no -Wrestrict.
    $<${gnu}:-Wno-restrict>)
  if(POSEVOTE_UNITY_BUILD AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # In a unity batch every source but the first is an included file, and GCC then warns for
    # each class of that source that holds a type from its anonymous namespace (a class pimpl
    # or a torch module tree): the ODR hazard that warning is for needs the file to be included
    # in two translation units, which a .cc never is. Without unity builds GCC says nothing.
    target_compile_options(${target} PRIVATE -Wno-subobject-linkage)
  endif()
endfunction()
