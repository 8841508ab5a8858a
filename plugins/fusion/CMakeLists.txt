# libposevote_fusion.so (only with POSEVOTE_WITH_TORCH): fusion/dftr, fusion/densefusion,
# fusion/concat, fusion/ffb6d. Three torch TUs (dftr.cc, densefusion.cc, ffb6d.cc); register.cc and
# entry.cc are torch-free.
posevote_add_plugin_library(NAME fusion ENTRY entry.cc
  SOURCES
    register.cc
    dftr.cc
    densefusion.cc
    ffb6d.cc
  LIBS posevote_nn)
