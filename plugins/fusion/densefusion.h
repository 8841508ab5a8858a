// Final fusions: gather the image features at the sampled pixels and combine them with the point
// features into one B×C×N tensor for the heads.
//
// fusion/densefusion [DFTr, after PVN3D/DenseFusion] (docs/references.md §1.5), rgb = gathered image
// features B×C_r×N, pts = B×C_p×N, w = `width`:
//   feat_1 = [rgb ‖ pts]                                          C_r + C_p
//   feat_2 = [ReLU(conv2_rgb)(rgb) ‖ ReLU(conv2_cld)(pts)]         2·256w
//   global = mean_N(ReLU(conv4)(ReLU(conv3)(feat_1))), repeated N  1024w  (conv3 → 512w)
//   output = [feat_1 ‖ feat_2 ‖ global]: 64+64 inputs, w = 1 → 128 + 512 + 1024 = 1664.
// The convs are 1×1 Conv1d with bias and torch's default initialisation (as nn.Conv1d), no BN.
// Module names as the reference: conv2_rgb, conv2_cld, conv3, conv4.
//
// fusion/concat [FFB6D]: output = [rgb ‖ pts], C_r + C_p channels (FFB6D: 64 + 64 = 128).
//
// Both are bound as the "final" fusion: Bind needs image_channels, H, W, point_channels and
// num_points, and returns {stage, image_channels 0, point_channels = fused width, num_points}.
// Fuse returns (undefined, B×C×N), or kInvalidArgument naming the stage and the field (image/point
// features, `choose`) when a shape or a pixel index does not fit.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <utility>

#include "posevote/config/schema.h"
#include "posevote/nn/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::fusion {

// out[b, c, n] = image[b, c, choose[b, n] / W, choose[b, n] % W]. image: B×C×H×W, choose: B×N
// int64 (row·W + col; B×1×N accepted). kInvalidArgument for a bad shape or an index outside
// [0, H·W).
util::Result<at::Tensor> GatherPixels(const at::Tensor& image, const at::Tensor& choose);

// Channel widths of DenseFusion for width multiplier w: round(256w), round(512w), round(1024w).
struct DenseFusionWidths {
  std::int64_t local = 256;    // conv2_rgb / conv2_cld outputs
  std::int64_t hidden = 512;   // conv3 output
  std::int64_t global = 1024;  // conv4 output
};
DenseFusionWidths DenseFusionWidthsFor(double width);

class DenseFusionImpl : public torch::nn::Module {
 public:
  DenseFusionImpl(std::int64_t rgb_channels, std::int64_t point_channels, const DenseFusionWidths& widths);
  // rgb: B×C_r×N, points: B×C_p×N → B×(C_r + C_p + 2·local + global)×N.
  at::Tensor forward(const at::Tensor& rgb, const at::Tensor& points);
  std::int64_t out_channels() const { return out_channels_; }

 private:
  std::int64_t out_channels_;
  torch::nn::Conv1d conv2_rgb_{nullptr}, conv2_cld_{nullptr}, conv3_{nullptr}, conv4_{nullptr};
};
TORCH_MODULE(DenseFusion);

struct DenseFusionOptions {
  double width = 1.0;  // channel multiplier of the 256/512/1024 convs (1 = [DFTr])
};
config::OptionsSchema<DenseFusionOptions> DenseFusionSchema();

class DenseFusionFinal final : public nn::FusionBlock {
 public:
  explicit DenseFusionFinal(const DenseFusionOptions& options);
  std::shared_ptr<torch::nn::Module> module() const override;
  DenseFusion fusion() const { return fusion_; }

 private:
  util::Result<nn::StageShape> BindImpl(const nn::StageShape& input) override;
  util::Result<std::pair<at::Tensor, at::Tensor>> FuseImpl(const at::Tensor& image_features,
                                                           const at::Tensor& point_features,
                                                           const nn::NetworkInput& input) override;
  DenseFusionOptions options_;
  nn::StageShape bound_;
  DenseFusion fusion_{nullptr};
};

struct ConcatOptions {};
config::OptionsSchema<ConcatOptions> ConcatSchema();

class ConcatFinal final : public nn::FusionBlock {
 public:
  explicit ConcatFinal(const ConcatOptions& options);
  // A module without parameters (valid after construction).
  std::shared_ptr<torch::nn::Module> module() const override;

 private:
  util::Result<nn::StageShape> BindImpl(const nn::StageShape& input) override;
  util::Result<std::pair<at::Tensor, at::Tensor>> FuseImpl(const at::Tensor& image_features,
                                                           const at::Tensor& point_features,
                                                           const nn::NetworkInput& input) override;
  nn::StageShape bound_;
  std::shared_ptr<torch::nn::Module> module_;
};

}  // namespace posevote::fusion
