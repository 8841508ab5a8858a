// backbone/randla: the point branch of [FFB6D] and [DFTr], the RandLA-Net encoder/decoder of the
// reference `models/RandLA/RandLANet.py` with FFB6D's stage split (docs/references.md §1.2). Default
// config (ConfigRandLA): 4 levels, 16-NN, sub-sampling ratio 4, d_out = [32, 64, 128, 256].
//
//   pre   fc0: Conv1d 9→8 + BN + LeakyReLU(0.2)                           8      N_0
//   ds_l  dilated residual block (2·d_l channels) on level l, then the max over the k-NN rows
//         of the first N_{l+1} points (pool)                              2·d_l  N_{l+1}
//         (ds0's full-resolution output is kept as the skip of the last decoder stage)
//   up_j  nearest-neighbour interpolation (interp of level L−1−j) back to N_{L−1−j} points,
//         concat [skip, interpolated], 1×1 conv + BN + LeakyReLU(0.2)             N_{L−1−j}
//         (out 2·d_{L−2−j}; the last stage: 2·d_0)
// with d_l = 2·round(16·2^l·width): for width 1, ds 64/128/256/512 and up 256/128/64/64 channels.
//
// Dilated residual block (d_in → 2d): mlp1 (d_in → d/2), LocSE + attentive pooling (d/2 → d/2),
// mlp2 on the encoding (d/2 → d/2), LocSE + attentive pooling (→ d), mlp2 (d → 2d, no activation)
// plus shortcut (d_in → 2d, no activation), LeakyReLU(0.2). LocSE's relative encoding per
// neighbour j of point i is [‖Δ‖, Δ, xyz_i, xyz_j] with Δ = xyz_i − xyz_j (10 channels);
// attentive pooling scores each channel with a bias-free 1×1 conv, softmaxes over the k
// neighbours, sums the weighted features and applies a 1×1 conv + BN + LeakyReLU. Every "+ BN"
// is pt_utils' BatchNorm (eps 1e-6, momentum 0.99) and every activation LeakyReLU(0.2): the
// RandLA `pytorch_utils.py` defaults, which docs/references.md §1.2 calls ReLU. The random sampling
// is the pyramid's: level l+1 is the first N_{l+1} points of level l (geometry/pyramid.h).
//
// Inputs: NetworkInput::cloud (B×9×N), xyz / neighbours / pool / interp per level; `levels`,
// `neighbours` and the level sizes must match the pyramid (CheckInput). Point features are B×C×N
// between stages. Module names follow the reference RandLA-Net state_dict (fc0.conv,
// fc0.bn.bn, dilated_res_blocks.0.lfa.att_pooling_1.fc, decoder_blocks.0.conv, ...); the
// [FFB6D]/[DFTr] checkpoints call them rndla_pre_stages, rndla_ds_stages, rndla_up_stages.
// Thread-safety: as nn::FeatureExtractor.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/nn/interfaces.h"
#include "posevote/nn/sync_batch_norm.h"
#include "posevote/util/status.h"

namespace posevote::backbones {

struct RandlaOptions {
  double width = 1.0;          // channel multiplier (1 = the reference's channels)
  int levels = 4;              // encoder levels; must equal the pyramid's level count
  int neighbours = 16;         // k of the pyramid's kNN; must equal the pyramid's
  int sub_sampling_ratio = 4;  // N_{l+1} = floor(N_l / ratio), as the pyramid was built
  double color_scale = 1.0;    // factor on the cloud's rgb rows before fc0 (1 = the reference's 0–255)
};

config::OptionsSchema<RandlaOptions> RandlaSchema();

// The building blocks, public for tests. Feature maps are B×C×N×k (or ×1), as in the reference.

// gather_neighbour: features B×C×N (any N ≥ the indices) and neighbours B×M×k → B×C×M×k.
torch::Tensor GatherNeighbours(const torch::Tensor& features, const torch::Tensor& neighbours);
// relative_pos_encoding: xyz B×N×3, neighbours B×N×k → B×10×N×k, [‖Δ‖, Δ, xyz_i, xyz_j].
torch::Tensor RelativePositionEncoding(const torch::Tensor& xyz, const torch::Tensor& neighbours);
// random_sample: features B×C×N, pool B×M×k → B×C×M, the max over each row's k neighbours.
torch::Tensor MaxPoolNeighbours(const torch::Tensor& features, const torch::Tensor& pool);
// nearest_interpolation: features B×C×M, interp B×N×1 → B×C×N.
torch::Tensor NearestInterpolation(const torch::Tensor& features, const torch::Tensor& interp);

// The RandLA pytorch_utils constants: BN eps and momentum, and the slope of the LeakyReLU that is
// the default activation of its Conv1d/Conv2d (and of the residual blocks' output).
inline constexpr double kBnEps = 1e-6;
inline constexpr double kBnMomentum = 0.99;
inline constexpr double kLeakySlope = 0.2;

// pt_utils.Conv2d(bn=True) with a 1×1 kernel: conv (no bias, He-normal init) → BN →
// LeakyReLU(0.2) (when `activation`; activation=None in the reference otherwise).
struct SharedMlpImpl : torch::nn::Module {
  SharedMlpImpl(int64_t in_channels, int64_t out_channels, bool with_activation);
  torch::Tensor forward(const torch::Tensor& x);  // B×C×N×k
  torch::nn::Conv2d conv{nullptr};
  nn::SyncBatchNorm2d bn{nullptr};  // registered as bn.bn (pt_utils' _BNBase wrapper)
  bool activation = true;
};
TORCH_MODULE(SharedMlp);

// Att_pooling(d_in, d_out): B×d_in×N×k → B×d_out×N×1.
struct AttentivePoolingImpl : torch::nn::Module {
  AttentivePoolingImpl(int64_t in_channels, int64_t out_channels);
  torch::Tensor forward(const torch::Tensor& feature_set);
  torch::nn::Conv2d fc{nullptr};  // d_in → d_in, no bias: the attention scores
  SharedMlp mlp{nullptr};
};
TORCH_MODULE(AttentivePooling);

// Building_block(d): two LocSE + attentive pooling rounds, B×d/2×N×1 → B×d×N×1.
struct BuildingBlockImpl : torch::nn::Module {
  explicit BuildingBlockImpl(int64_t d_out);
  torch::Tensor forward(const torch::Tensor& xyz, const torch::Tensor& features, const torch::Tensor& neighbours);
  SharedMlp mlp1{nullptr}, mlp2{nullptr};
  AttentivePooling att_pooling_1{nullptr}, att_pooling_2{nullptr};
};
TORCH_MODULE(BuildingBlock);

// Dilated_res_block(d_in, d): B×d_in×N×1 → B×2d×N×1.
struct DilatedResBlockImpl : torch::nn::Module {
  DilatedResBlockImpl(int64_t d_in, int64_t d_out);
  torch::Tensor forward(const torch::Tensor& features, const torch::Tensor& xyz, const torch::Tensor& neighbours);
  SharedMlp mlp1{nullptr}, mlp2{nullptr}, shortcut{nullptr};
  BuildingBlock lfa{nullptr};
};
TORCH_MODULE(DilatedResBlock);

struct RandlaNet;  // fc0, dilated_res_blocks, decoder_blocks (randla.cc)

class RandlaBackbone final : public nn::FeatureExtractor {
 public:
  static constexpr const char* kKey = "backbone/randla";
  explicit RandlaBackbone(const RandlaOptions& options);
  ~RandlaBackbone() override;

  bool is_image() const override { return false; }
  std::vector<nn::StageShape> Stages() const override;  // ds0..ds{L−1}, up0..up{L−1}
  // cloud B×9×N float and the pyramid tensors for the bound N, `levels` and `neighbours`; the
  // error names the param and the pyramid field.
  util::Status CheckInput(const nn::NetworkInput& input) const override;
  std::shared_ptr<torch::nn::Module> module() const override;

  const RandlaOptions& options() const { return options_; }

 private:
  // Errors (kInvalidArgument): a width that makes a layer 0 channels wide; num_points too few
  // for `levels` levels of at least `neighbours` points at `sub_sampling_ratio`. The modules are
  // built on the first successful Bind.
  util::Status BindImpl(int image_height, int image_width, int num_points) override;
  util::Result<State> BeginImpl(const nn::NetworkInput& input) override;
  // Stages must run in order (ds0 first); kFailedPrecondition otherwise.
  util::Status RunStageImpl(const std::string& stage, const nn::NetworkInput& input, State& state) override;

  RandlaOptions options_;
  std::shared_ptr<RandlaNet> net_;
  std::vector<nn::StageShape> stages_;
  std::vector<int> level_points_;  // N_0 .. N_L
};

}  // namespace posevote::backbones
