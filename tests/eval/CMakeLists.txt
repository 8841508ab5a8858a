posevote_add_test(NAME eval_test SOURCES metrics_test.cc)
