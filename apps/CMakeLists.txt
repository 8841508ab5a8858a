# The posevote command line.
file(GLOB POSEVOTE_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(POSEVOTE_APP_SOURCES)
  add_executable(posevote ${POSEVOTE_APP_SOURCES})
  posevote_warnings(posevote)
  target_link_libraries(posevote PRIVATE posevote_core CLI11::CLI11 nlohmann_json::nlohmann_json)
  install(TARGETS posevote RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
