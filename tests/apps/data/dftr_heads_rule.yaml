# fusion/dftr's cross-field rule "heads divides dim" broken at ds3 (3 heads, dim 128): refused by
# check-config at the heads param (cli_test, CheckConfigRunsThePluginsCrossFieldRules).
posevote: 1
preprocess: {num_points: 2048, pyramid: {levels: 4, neighbours: 16, sub_sampling_ratio: 4}}
predictor:
  type: predictor/learned
  params:
    image_height: 120
    image_width: 160
    num_points: 2048
    num_classes: 7
    rgb_backbone: {type: backbone/resnet34_psp, params: {width: 0.25}}
    point_backbone: {type: backbone/randla, params: {width: 0.25}}
    fusion:
      - {at: ds3, type: fusion/dftr, params: {dim: 128, heads: 3, layers: 1}}
    final_fusion: {type: fusion/densefusion, params: {width: 0.25}}
    head: {type: head/keypoint_offsets, params: {keypoints: 8, widths: [256, 128, 64]}}
voter: {type: voter/wvwv}
