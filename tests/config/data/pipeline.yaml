# A full pipeline config in the shape of docs/architecture.md §4.
posevote: 1                      # config format version
plugin_path: []                  # optional extra plugin folders
objects: {from: dataset}         # or a models folder + keypoints files
preprocess: {num_points: 12800, fill_holes: false, normals: reference}
predictor:
  type: predictor/learned
  params:
    weights: models/dftr-synth-tiny.pt
    rgb_backbone:   {type: backbone/resnet34_psp, params: {width: 1.0}}
    point_backbone: {type: backbone/randla, params: {neighbours: 16}}
    fusion:
      - {at: ds3, type: fusion/dftr, params: {dim: 2048, heads: 2, layers: 1}}
      - {at: up0, type: fusion/dftr, params: {dim: 512, heads: 2, layers: 1}}
    final_fusion: {type: fusion/densefusion}
    head: {type: head/keypoint_offsets, params: {keypoints: 8, center: true, confidence: true}}
voter:   {type: voter/wvwv, params: {top_k: 80}}
solver:  {type: solver/kabsch}
refiner: {type: refiner/ceres, params: {loss: huber, scale_m: 0.005}}   # optional
