# PVN3D-tiny: the graph of configs/pvn3d.yaml (ResNet34-PSPNet + PointNet++ MSG, no stage fusion,
# DenseFusion, heads without confidences, classic MeanShift h = 0.08 m) scaled down like
# configs/dftr-tiny.yaml to run on a 2-core CPU. What was scaled:
#   - image 480×640 → 120×160;
#   - points 12 288 → 2 048, and the set abstraction centres 2048/1024/512/128 → 512/256/128/32
#     (the radii and nsample 16/32 stay: the scene is as large as before, only sparser);
#   - channel widths × 0.25 in both backbones and the DenseFusion convs;
#   - head hidden widths 1024/512/128 → 256/128/64 (the keypoint head's 1024/512/256 → 256/128/128);
#   - num_classes 22 → 7 (background + the 6 built-in objects of `posevote synth`, ids 1–6).
# Parameters, forward time and peak memory: docs/benchmarks.md, "Network forward" (network_benchmark).
#   posevote check-config configs/pvn3d-tiny.yaml
posevote: 1
preprocess:
  num_points: 2048
  seed: 0
  normals: reference
  pyramid: {levels: 1, neighbours: 16, sub_sampling_ratio: 4}
predictor:
  type: predictor/learned
  params:
    weights: ""               # untrained; `posevote train --config configs/pvn3d-tiny.yaml --dataset DIR --out RUN` trains it
    image_height: 120
    image_width: 160
    num_points: 2048
    num_classes: 7            # background + posevote synth's objects 1–6
    rgb_backbone: {type: backbone/resnet34_psp, params: {width: 0.25, final: pvn3d}}
    point_backbone:
      type: backbone/pointnet2
      params: {width: 0.25, npoints: [512, 256, 128, 32],
               radii: [0.0175, 0.025, 0.025, 0.05, 0.05, 0.1, 0.1, 0.2], nsamples: [16, 32]}
    final_fusion: {type: fusion/densefusion, params: {width: 0.25}}
    head: {type: head/keypoint_offsets, params: {keypoints: 8, widths: [256, 128, 64], kp_widths: [256, 128, 128],
                                                   confidence: false}}
voter: {type: voter/meanshift, params: {variant: classic, bandwidth_m: 0.08}}
solver: {type: solver/kabsch}
