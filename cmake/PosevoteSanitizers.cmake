# -DPOSEVOTE_SANITIZE=ON builds everything with ASan + UBSan. Applied globally so that
# plugins, core and tests agree (mixing instrumented and plain code breaks ASan's checks).
#
# POSEVOTE_SANITIZER_FLAGS (default "-O1 -g1") come after the build type's flags, so they set
# the optimisation level of a sanitizer tree whatever CMAKE_BUILD_TYPE says: -O1 is the level
# ASan's authors recommend (readable stacks, near -O2 speed for instrumented code) and compiles
# the Eigen/PCL-heavy translation units much faster than -O2/-O3; -g1 (line tables only) gives
# the file:line of every frame in a report at a fraction of -g's compile and link cost. Set it
# to "" to keep the build type's own flags.
set(POSEVOTE_SANITIZER_FLAGS "-O1 -g1" CACHE STRING
    "Optimisation/debug flags appended in POSEVOTE_SANITIZE and POSEVOTE_TSAN builds")
separate_arguments(_posevote_sanitizer_flags UNIX_COMMAND "${POSEVOTE_SANITIZER_FLAGS}")
if(POSEVOTE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
    ${_posevote_sanitizer_flags})
  add_link_options(-fsanitize=address,undefined)
  # Under ASan Eigen stops assuming glibc's 16-byte-aligned malloc (__SANITIZE_ADDRESS__) and
  # switches to its offset "handmade" aligned allocator, while Debian's PCL and Ceres were built
  # with the plain one: a buffer allocated inline in our code and freed inside PCL is then a
  # bad free (seen in PCL's IntegralImageNormalEstimation destructor). Keep Eigen's ABI.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()
# -DPOSEVOTE_TSAN=ON builds everything with ThreadSanitizer (tests/concurrency; see
# docs/reliability.md). Not combinable with POSEVOTE_SANITIZE.
if(POSEVOTE_TSAN)
  if(POSEVOTE_SANITIZE)
    message(FATAL_ERROR "POSEVOTE_TSAN and POSEVOTE_SANITIZE cannot be combined")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer ${_posevote_sanitizer_flags})
  add_link_options(-fsanitize=thread)
endif()
