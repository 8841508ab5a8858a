# DFTr [DFTr, ICCV 2023] at the paper / released-code sizes (docs/references.md §1): ResNet34-PSPNet and
# RandLA-Net branches, DFTr blocks (2 heads, 1 layer) at ds3 (dim 2048) and up0 (dim 512),
# DenseFusion final fusion (1664 channels per point), heads for 8 keypoints + the center.
# 480×640 images and 12 800 points are fixed by the blocks' positional embeddings.
# 138.65 M parameters (555 MB fp32); one 480×640 / 12 800-point forward peaks at 1.58 GiB resident on
# the CPU (measured: build/bin/network_benchmark --benchmark_filter=full; README, docs/network.md).
#   posevote check-config configs/dftr.yaml
posevote: 1
preprocess:
  num_points: 12800
  seed: 0
  normals: reference
  pyramid: {levels: 4, neighbours: 16, sub_sampling_ratio: 4}
predictor:
  type: predictor/learned
  params:
    weights: ""               # a posevote checkpoint, or a reference state_dict with weights_format: reference
    image_height: 480
    image_width: 640
    num_points: 12800
    num_classes: 22           # YCB-Video: 21 objects + background
    rgb_backbone: {type: backbone/resnet34_psp, params: {width: 1.0}}
    point_backbone: {type: backbone/randla, params: {width: 1.0}}
    fusion:
      - {at: ds3, type: fusion/dftr, params: {dim: 2048, heads: 2, layers: 1, variant: paper}}
      - {at: up0, type: fusion/dftr, params: {dim: 512, heads: 2, layers: 1, variant: paper}}
    final_fusion: {type: fusion/densefusion, params: {width: 1.0}}
    head: {type: head/keypoint_offsets, params: {keypoints: 8}}
voter: {type: voter/wvwv, params: {top_k: 80}}
solver: {type: solver/kabsch}
