# -DPOSEVOTE_SANITIZE=ON builds everything with ASan + UBSan. Applied globally so that
# plugins, core and tests agree (mixing instrumented and plain code breaks ASan's checks).
if(POSEVOTE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
