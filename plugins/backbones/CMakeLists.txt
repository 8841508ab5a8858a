# libposevote_backbones.so: the feature extractors backbone/resnet34_psp (image branch) and
# backbone/randla (point branch) of [FFB6D]/[DFTr], and backbone/pointnet2 (point branch of
# [PVN3D]), as LibTorch modules. Built only with POSEVOTE_WITH_TORCH (plugins/CMakeLists.txt). One
# torch TU per backbone (~14 s each); pointnet2_grouping.cc is torch-free.
posevote_add_plugin_library(NAME backbones ENTRY entry.cc
  SOURCES
    register.cc
    resnet34_psp.cc
    randla.cc
    pointnet2.cc
    pointnet2_grouping.cc
  LIBS posevote_nn)
