posevote_add_test(NAME config_test SOURCES config_test.cc)
