# A PyTorch model's outputs replayed (predictor/replay, docs/python.md "Replay"): per frame the
# .npz that posevote.replay.save_outputs wrote at ROOT/SPLIT/SCENE/replay/IMAGE.npz (or
# DIR/SCENE/IMAGE.npz with predictor.params.dir=DIR), through any voter:
#   posevote eval --config configs/replay.yaml --dataset ROOT --compare-voter voter/meanshift
# The pipeline votes with the file's points; the preprocess runs only as a frame check, so it is
# kept small. For a network that predicts directions only (DFTr), set
# predictor.params.directions_only=true (then only direction voters compose).
posevote: 1
preprocess: {num_points: 64, seed: 0, normals: none, pyramid: {levels: 0}}  # replay reads neither
predictor:
  type: predictor/replay
  params: {dir: "", center: true}
mask_filter: {enabled: false}
voter: {type: voter/wvwv, params: {top_k: 80}}
solver: {type: solver/kabsch}
