# FFB6D [FFB6D, CVPR 2021] at the paper sizes (docs/references.md §3.7): the ResNet34-PSPNet and RandLA-Net
# branches of configs/dftr.yaml with FFB6D's bidirectional fusion module (fusion/ffb6d) after every
# one of the 4 encoder and 3 decoder stages (ds0…ds3, up0…up2), the plain 64 + 64 = 128-channel
# concatenation as the final fusion, and FFB6D's heads (128 → 128 → 128 → 128 → out, no
# confidence heads). The fusion indices (16 nearest pixels per point, nearest point per pixel, in
# 3-D, at the encoder strides 4/8/8/8 and decoder strides 4/2/2) come from the preprocess pyramid
# (fusion_indices: true). Voting as the reference evaluates: blurring MeanShift, h = 0.04 m
# (docs/references.md §3.1; FFB6D's pvn3d_eval_utils_kpls.py). Switch to WVWV with
#   posevote check-config configs/ffb6d.yaml --set voter.type=voter/wvwv
# (without confidence heads WVWV weights every vote 1).
# Parameters, forward time and peak memory: docs/benchmarks.md, "Network forward" (network_benchmark).
#   posevote check-config configs/ffb6d.yaml
posevote: 1
preprocess:
  num_points: 12800
  seed: 0
  normals: reference
  pyramid: {levels: 4, neighbours: 16, sub_sampling_ratio: 4, fusion_indices: true,
            encoder_strides: [4, 8, 8, 8], decoder_strides: [4, 2, 2], fusion_neighbours: 16}
predictor:
  type: predictor/learned
  params:
    weights: ""               # a posevote checkpoint, or a reference FFB6D state_dict with weights_format: reference
    image_height: 480
    image_width: 640
    num_points: 12800
    num_classes: 22           # YCB-Video: 21 objects + background
    rgb_backbone: {type: backbone/resnet34_psp, params: {width: 1.0}}
    point_backbone: {type: backbone/randla, params: {width: 1.0}}
    fusion:
      - {at: ds0, type: fusion/ffb6d}
      - {at: ds1, type: fusion/ffb6d}
      - {at: ds2, type: fusion/ffb6d}
      - {at: ds3, type: fusion/ffb6d}
      - {at: up0, type: fusion/ffb6d}
      - {at: up1, type: fusion/ffb6d}
      - {at: up2, type: fusion/ffb6d}
    final_fusion: {type: fusion/concat}
    head: {type: head/keypoint_offsets, params: {keypoints: 8, widths: [128, 128, 128], confidence: false}}
voter: {type: voter/meanshift, params: {variant: blurring, bandwidth_m: 0.04}}
solver: {type: solver/kabsch}
