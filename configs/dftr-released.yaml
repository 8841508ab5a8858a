# DFTr as the released code builds it (junzastar/DFTr_Voting models/my_fusion_block/DFTr.py; the
# `released` variant of fusion/dftr, plugins/fusion/README.md): the network a checkpoint trained
# with the reference code fits. Otherwise configs/dftr.yaml: ResNet34-PSPNet and RandLA-Net,
# DFTr blocks at ds3 (dim 2048) and up0 (dim 512), DenseFusion, 8 keypoints + the center.
#   posevote weights import --config configs/dftr-released.yaml --reference CKPT.pth --out dftr.pt
#   posevote check-config configs/dftr-released.yaml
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
      - {at: ds3, type: fusion/dftr, params: {dim: 2048, heads: 2, layers: 1, variant: released}}
      - {at: up0, type: fusion/dftr, params: {dim: 512, heads: 2, layers: 1, variant: released}}
    final_fusion: {type: fusion/densefusion, params: {width: 1.0}}
    head: {type: head/keypoint_offsets, params: {keypoints: 8}}
voter: {type: voter/wvwv, params: {top_k: 80}}
solver: {type: solver/kabsch}
