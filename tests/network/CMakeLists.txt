# network_test: nn::Network and predictor/learned on the real plugin libraries (torch only).
# reference_keys_test: strict imports of the full-size reference networks' state_dict tables
# (tests/data/reference_keys, issue 15).
if(POSEVOTE_WITH_TORCH)
  posevote_add_test(NAME network_test SOURCES network_test.cc LIBS posevote_nn PLUGINS)
  posevote_add_test(NAME reference_keys_test SOURCES reference_keys_test.cc LIBS posevote_nn PLUGINS)
endif()
