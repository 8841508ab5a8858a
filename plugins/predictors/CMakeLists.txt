# libposevote_predictors.so: torch-free field predictors (oracle, replay).
posevote_add_plugin_library(NAME predictors ENTRY entry.cc SOURCES oracle.cc replay.cc register.cc)
