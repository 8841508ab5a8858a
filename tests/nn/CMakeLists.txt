# libposevote_nn (the torch side of core): the network input builder, the 1×1 convolutions.
if(POSEVOTE_WITH_TORCH)
  posevote_add_test(NAME nn_test SOURCES input_test.cc conv_test.cc LIBS posevote_nn)
endif()
