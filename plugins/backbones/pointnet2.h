// backbone/pointnet2: the point branch of [PVN3D], PointNet++ with multi-scale grouping
// (`pvn3d/lib/pointnet2_utils` Pointnet2MSG, docs/references.md §3.8), split into the shared stage names so
// that predictor/learned can pair it with backbone/resnet34_psp:
//
//   input  xyz = cloud rows 0–2 (B×N×3), features = cloud rows 3–8 (rgb 0–255, normal: 6 ch)
//   ds_l   set abstraction l (l = 0…3): npoint_l centres by furthest point sampling over the
//          level-l points (level 0 = all N), for each scale s the ball query (radius r_{l,s},
//          nsample_s) around each centre, [xyz_j − centre ‖ features_j] (3 + C), a shared MLP of
//          1×1 Conv2d + BN + ReLU layers, the max over the nsample neighbours; the scales are
//          concatenated. Paper sizes (N = 12 288): npoint 2048/1024/512/128, radii
//          (0.0175, 0.025), (0.025, 0.05), (0.05, 0.1), (0.1, 0.2) m, nsample (16, 32),
//          MLPs [16,16,32]+[32,32,64] → 96, [64,64,128]+[64,96,128] → 256,
//          [128,196,256]+[128,196,256] → 512, [256,256,512]+[256,384,512] → 1024 channels.
//   up_j   feature propagation FP_{3−j} (j = 0…3) to level l = 3 − j: inverse-distance weighted
//          3-NN interpolation of the level-(l+1) features, [interpolated ‖ skip of level l], a
//          shared MLP: 1024+512 → [512,512], 512+256 → [512,512], 512+96 → [256,256],
//          256+6 → [128,128]; up3 gives 128 channels at every one of the N points.
// Channels are the reference's times `width` (rounded; the 6 input features stay 6). The
// sampling and grouping (furthest point sampling, ball query, 3-NN) run on the CPU in Begin
// (pointnet2_grouping.h), once per batch element, and do not depend on the features; the
// indices then drive torch gathers, so gradients flow to every parameter as with the CUDA ops.
// A stage block (fusion/ffb6d, fusion/dftr) may replace the features between stages; the skips
// are the (fused) stage inputs, as in randla.
//
// Module names follow the reference state_dict: SA_modules.<l>.mlps.<s>.layer<k>.{conv,bn},
// FP_modules.<i>.mlp.layer<k>.{conv,bn} (pt_utils.SharedMLP; its `bn.bn.` is our `bn.`), with
// FP_modules[i] the propagation to level i (so up0 runs FP_modules.3). PVN3D's checkpoint calls
// the whole module `pointnet2.` (docs/network.md).
// Thread-safety: as nn::FeatureExtractor (the per-batch indices live in the State).
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/nn/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::backbones {

struct PointNet2Options {
  double width = 1.0;                             // channel multiplier (1 = the reference's channels)
  std::vector<int> npoints = {2048, 1024, 512, 128};  // centres per set abstraction level
  std::vector<double> radii = {0.0175, 0.025, 0.025, 0.05, 0.05, 0.1, 0.1, 0.2};  // m, level-major: 2 per level
  std::vector<int> nsamples = {16, 32};           // neighbours per scale (the same at every level)
  double color_scale = 1.0;                       // factor on the cloud's rgb rows (1 = the reference's 0–255)
};

config::OptionsSchema<PointNet2Options> PointNet2Schema();

struct PointNet2Net;  // the torch module tree (pointnet2.cc)

class PointNet2Backbone final : public nn::FeatureExtractor {
 public:
  static constexpr const char* kKey = "backbone/pointnet2";
  explicit PointNet2Backbone(const PointNet2Options& options);
  ~PointNet2Backbone() override;

  bool is_image() const override { return false; }
  std::vector<nn::StageShape> Stages() const override;  // ds0..ds3, up0..up3
  // input.cloud must be B×9×N float (N as bound) with finite coordinates.
  util::Status CheckInput(const nn::NetworkInput& input) const override;
  std::shared_ptr<torch::nn::Module> module() const override;

  const PointNet2Options& options() const { return options_; }

 private:
  // Errors (kInvalidArgument, naming the param): not 4 levels, npoints not strictly decreasing
  // from at most num_points, fewer than 3 centres at the last level (3-NN), radii not
  // 2 per level or not positive, nsamples not 2 positive counts, a width that leaves a layer
  // 0 channels wide.
  util::Status BindImpl(int image_height, int image_width, int num_points) override;
  util::Result<State> BeginImpl(const nn::NetworkInput& input) override;
  util::Status RunStageImpl(const std::string& stage, const nn::NetworkInput& input, State& state) override;

  PointNet2Options options_;
  std::shared_ptr<PointNet2Net> net_;
  std::vector<nn::StageShape> stages_;
  std::vector<int> level_points_;  // N, npoints...
};

}  // namespace posevote::backbones
