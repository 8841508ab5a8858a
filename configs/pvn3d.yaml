# PVN3D [PVN3D, CVPR 2020] at the paper sizes (docs/references.md §3.4, §3.8): ResNet34-PSPNet image branch
# and PointNet++ MSG point branch (backbone/pointnet2: npoint 2048/1024/512/128, radii
# (0.0175, 0.025), (0.025, 0.05), (0.05, 0.1), (0.1, 0.2) m, nsample 16/32, feature propagation
# back to all 12 288 points), no fusion between the branches, DenseFusion as the final fusion,
# and heads 1024 → 512 → 128 (keypoints: 256) → out without confidences. Voting as the reference evaluates:
# classic MeanShift, h = 0.08 m (docs/references.md §3.1, pvn3d_eval_utils.py). Switch to WVWV with
#   posevote check-config configs/pvn3d.yaml --set voter.type=voter/wvwv
# The image branch ends in PVN3D's `final` (conv1×1 64 → 128, no LogSoftmax: `final: pvn3d`), so
# DenseFusion gives 128 + 128 + 512 + 1024 = 1792 channels per point as in pvn3d.py; the keypoint
# head's last hidden layer is 256 wide (`kp_widths`), the seg and center heads' 128.
# The point pyramid is not used by PointNet++ (it samples and groups on its own); one level keeps
# the preprocess cheap. Parameters, forward time and peak memory: docs/benchmarks.md, "Network forward".
#   posevote check-config configs/pvn3d.yaml
posevote: 1
preprocess:
  num_points: 12288           # 8192 + 4096 (docs/references.md §3.4)
  seed: 0
  normals: reference
  pyramid: {levels: 1, neighbours: 16, sub_sampling_ratio: 4}
predictor:
  type: predictor/learned
  params:
    weights: ""               # a posevote checkpoint, or a reference PVN3D state_dict with weights_format: reference
    image_height: 480
    image_width: 640
    num_points: 12288
    num_classes: 22           # YCB-Video: 21 objects + background
    rgb_backbone: {type: backbone/resnet34_psp, params: {width: 1.0, final: pvn3d}}
    point_backbone:
      type: backbone/pointnet2
      params: {width: 1.0, npoints: [2048, 1024, 512, 128],
               radii: [0.0175, 0.025, 0.025, 0.05, 0.05, 0.1, 0.1, 0.2], nsamples: [16, 32]}
    final_fusion: {type: fusion/densefusion, params: {width: 1.0}}
    head: {type: head/keypoint_offsets, params: {keypoints: 8, widths: [1024, 512, 128], kp_widths: [1024, 512, 256],
                                                   confidence: false}}
voter: {type: voter/meanshift, params: {variant: classic, bandwidth_m: 0.08}}
solver: {type: solver/kabsch}
