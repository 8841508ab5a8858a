# DFTr-tiny: the graph of configs/dftr.yaml (same stages, same two DFTr blocks at ds3 and up0,
# DenseFusion, the same heads) scaled down to train on a 2-core CPU. What was scaled:
#   - image 480×640 → 120×160 (the stage strides stay: ds3 15×20, up0 30×40 tokens);
#   - points 12 800 → 2 048 (levels 2048/512/128/32, ds3 8 points, up0 32 points);
#   - channel widths × 0.25 in the image backbone and the DenseFusion convs; the point backbone
#     keeps the reference's widths (width 1: its first layer has 8 channels, not 2) and takes its
#     colours at 1/255 (color_scale), on the scale of the coordinates and normals: trained from
#     scratch, a 2-channel first layer fed 0–255 colours saw colour and almost no shape
#     (docs/training.md, "What limits learning");
#   - DFTr dims 2048 → 128 (ds3) and 512 → 64 (up0), still 2 heads and 1 layer;
#   - head hidden widths 1024/512/128 → 256/128/64;
#   - num_classes 22 → 7 (background + the 6 built-in objects of `posevote synth`, ids 1–6).
# 4.26 M parameters (17.0 MB fp32); one forward peaks at 276 MiB resident (measured:
# build/bin/network_benchmark --benchmark_filter=tiny, counters params_M and peak_rss_MiB).
#   posevote check-config configs/dftr-tiny.yaml
posevote: 1
preprocess:
  num_points: 2048
  seed: 0
  normals: reference
  pyramid: {levels: 4, neighbours: 16, sub_sampling_ratio: 4}
predictor:
  type: predictor/learned
  params:
    weights: ../models/dftr-synth-tiny.pt   # relative to this file; trained by the train: recipe below
    image_height: 120
    image_width: 160
    num_points: 2048
    num_classes: 7           # background + posevote synth's objects 1–6
    rgb_backbone: {type: backbone/resnet34_psp, params: {width: 0.25}}
    point_backbone: {type: backbone/randla, params: {width: 1.0, color_scale: 0.00392156862745098}}   # 1/255
    fusion:
      - {at: ds3, type: fusion/dftr, params: {dim: 128, heads: 2, layers: 1, variant: paper}}
      - {at: up0, type: fusion/dftr, params: {dim: 64, heads: 2, layers: 1, variant: paper}}
    final_fusion: {type: fusion/densefusion, params: {width: 0.25}}
    head: {type: head/keypoint_offsets, params: {keypoints: 8, widths: [256, 128, 64]}}
# WVWV with Huber IRLS on the point-to-line distances (posevote's robust option; the paper's plain
# weighted least squares is `robust: {loss: none}`), chosen on the validation split
# data/synth-val (seed 3 000 000): docs/training.md.
voter: {type: voter/wvwv, params: {top_k: 80, robust: {loss: huber, scale_m: 0.02}}}
solver: {type: solver/kabsch}
# Training recipe of the shipped model models/dftr-synth-tiny.pt (docs/training.md, "The shipped
# model", has the exact commands): `posevote synth --seed 1` data (100 scenes × 10 frames,
# 160×120), `posevote train --epochs 16` with canonical symmetric targets, BatchNorm
# recalibration after every epoch and bf16 steps (three --set flags: bf16 needs AVX-512 BF16,
# and float32 trains the same at 1.4× the time), one learning-rate triangle over the 16 epochs,
# then `--resume --epochs 24 --set train.max_lr=3e-4` (the rate only falls from there); epoch 24,
# chosen on a validation split (seed 3 000 000); 122 min of training on the 2-core machine.
train:
  epochs: 16
  batch_size: 2
  seed: 1
  lr_cycles: 1
  val_fraction: 0.01
  max_val_frames: 10
