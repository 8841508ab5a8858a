# The FFB6D / PVN3D plugin sets (issue 6): fusion/ffb6d and backbone/pointnet2 against independent
# computations (units_test), and the composed networks of configs/ffb6d*.yaml and
# configs/pvn3d*.yaml through the real plugin loader (network_test). Torch only.
if(POSEVOTE_WITH_TORCH)
  posevote_add_test(NAME ffb6d_pvn3d_units_test SOURCES units_test.cc
    LIBS posevote_fusion_impl posevote_backbones_impl posevote_nn)
  posevote_add_test(NAME ffb6d_pvn3d_network_test SOURCES network_test.cc LIBS posevote_nn PLUGINS)
endif()
