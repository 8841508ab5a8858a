# FFB6D-tiny: the graph of configs/ffb6d.yaml (the same 7 fusion/ffb6d modules at ds0…ds3 and
# up0…up2, concat final fusion, FFB6D's heads without confidences, blurring MeanShift h = 0.04 m)
# scaled down like configs/dftr-tiny.yaml to run on a 2-core CPU. What was scaled:
#   - image 480×640 → 120×160 (the strides stay: fusion maps 30×40 at stride 4, 15×20 at 8, 60×80 at 2);
#   - points 12 800 → 2 048 (levels 2048/512/128/32; fusion stages 512/128/32/8 and 32/128/512 points);
#   - channel widths × 0.25 in both backbones (the fusion convs follow the stage channels);
#   - head hidden widths 128/128/128 → 32/32/32 (the concat gives 16 + 16 = 32 channels);
#   - num_classes 22 → 7 (background + the 6 built-in objects of `posevote synth`, ids 1–6).
# Parameters, forward time and peak memory: docs/benchmarks.md, "Network forward" (network_benchmark).
#   posevote check-config configs/ffb6d-tiny.yaml
posevote: 1
preprocess:
  num_points: 2048
  seed: 0
  normals: reference
  pyramid: {levels: 4, neighbours: 16, sub_sampling_ratio: 4, fusion_indices: true,
            encoder_strides: [4, 8, 8, 8], decoder_strides: [4, 2, 2], fusion_neighbours: 16}
predictor:
  type: predictor/learned
  params:
    weights: ""               # untrained; `posevote train --config configs/ffb6d-tiny.yaml --dataset DIR --out RUN` trains it
    image_height: 120
    image_width: 160
    num_points: 2048
    num_classes: 7            # background + posevote synth's objects 1–6
    rgb_backbone: {type: backbone/resnet34_psp, params: {width: 0.25}}
    point_backbone: {type: backbone/randla, params: {width: 0.25}}
    fusion:
      - {at: ds0, type: fusion/ffb6d}
      - {at: ds1, type: fusion/ffb6d}
      - {at: ds2, type: fusion/ffb6d}
      - {at: ds3, type: fusion/ffb6d}
      - {at: up0, type: fusion/ffb6d}
      - {at: up1, type: fusion/ffb6d}
      - {at: up2, type: fusion/ffb6d}
    final_fusion: {type: fusion/concat}
    head: {type: head/keypoint_offsets, params: {keypoints: 8, widths: [32, 32, 32], confidence: false}}
voter: {type: voter/meanshift, params: {variant: blurring, bandwidth_m: 0.04}}
solver: {type: solver/kabsch}
