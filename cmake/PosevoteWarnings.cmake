# posevote_warnings(target): the project's warning set, applied to its own targets only.
function(posevote_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow=local
    -Wnon-virtual-dtor -Woverloaded-virtual
    # GCC 12 false positive on "literal" + std::string&& (GCC bug 105329).
    -Wno-restrict)
endfunction()
