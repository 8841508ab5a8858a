// backbone/resnet34_psp: the image branch of [FFB6D] and [DFTr], ResNet34 + PSPNet as in the
// reference `models/cnn/pspnet.py` and `extractors.py` (docs/references.md §1.2), stage by stage:
//
//   pre  conv7×7 s2 + BN + ReLU + maxpool3 s2                          64   H/4
//   ds0  layer1 (3 BasicBlocks)                                         64   H/4
//   ds1  layer2 (4 blocks, the first stride 2)                         128   H/8
//   ds2  layer3 (6) + layer4 (3), stride 1 and no dilation             512   H/8
//   ds3  PSP (avg-pool 1,2,3,6 → 1×1 conv → bilinear up, framework
//        default align_corners = false; concat 5×512 → 1×1 → 1024, ReLU) + Dropout2d 0.3
//   up0  PSPUpsample (bilinear ×2, align_corners = true → conv3×3 → BN → PReLU) 1024→256
//        + Dropout2d 0.15                                              256   H/4
//   up1  PSPUpsample 256→64 + the same Dropout2d                        64   H/2
//   up2  `final` = conv1×1 64→64 + LogSoftmax over channels             64   H/2
//   up3  PSPUpsample 64→64, then the same `final` again (shared weights) 64   H
//
// With `final: pvn3d` the end is [PVN3D]'s Modified_PSPNet (pvn3d/lib/pspnet.py, docs/references.md §3.8):
//   up2  identity (PVN3D runs no `final` at H/2)                        64   H/2
//   up3  PSPUpsample 64→64, then `final` = conv1×1 64→128, no LogSoftmax 128  H
//
// The quirks are the reference's: the ResNet34 `_make_layer` ignores its dilation, so layers 3
// and 4 are plain stride-1 blocks; `final` is applied twice with one parameter set. Channels are
// the reference's times `width` (rounded). The input is B×3×H×W float RGB 0–255 (no
// normalisation); H and W must be multiples of 8 so that up3 is H×W again (the final fusion
// gathers its pixels with `choose`).
//
// Module names follow the reference PSPNet's state_dict (feats.conv1, feats.layer3.0.conv1,
// psp.stages.0.1, psp.bottleneck, up_1.conv.1, final.0, ...); see README.md for the mapping from
// the [FFB6D]/[DFTr] checkpoint names (cnn_pre_stages, cnn_ds_stages, cnn_up_stages).
// Thread-safety: as nn::FeatureExtractor. Weights come from torch's default initialisers (and
// the reference's He-normal for the ResNet convs) under the caller's torch seed.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/nn/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::backbones {

enum class PspFinal { kFfb6d, kPvn3d };  // the branch's end, `final` in the schema
struct ResNet34PspOptions {
  double width = 1.0;                         // channel multiplier (1 = the reference's channels)
  std::vector<int> psp_sizes = {1, 2, 3, 6};  // PSP pyramid pooling output sizes
  double psp_dropout = 0.3;                   // Dropout2d after the PSP module (drop_1)
  double up_dropout = 0.15;                   // Dropout2d after up0 and up1 (drop_2)
  PspFinal final = PspFinal::kFfb6d;          // ffb6d: 64→64 + LogSoftmax at up2 and up3; pvn3d: 64→128 at up3
};

config::OptionsSchema<ResNet34PspOptions> ResNet34PspSchema();

struct ResNet34PspNet;  // the torch module tree (resnet34_psp.cc)

class ResNet34PspBackbone final : public nn::FeatureExtractor {
 public:
  static constexpr const char* kKey = "backbone/resnet34_psp";
  explicit ResNet34PspBackbone(const ResNet34PspOptions& options);
  ~ResNet34PspBackbone() override;

  bool is_image() const override { return true; }
  std::vector<nn::StageShape> Stages() const override;  // ds0..ds3, up0..up3
  // input.rgb must be B×3×H×W float for the bound H×W.
  util::Status CheckInput(const nn::NetworkInput& input) const override;
  std::shared_ptr<torch::nn::Module> module() const override;

  const ResNet34PspOptions& options() const { return options_; }

 private:
  // Errors (kInvalidArgument): a width that makes a layer 0 channels wide (`final: ffb6d` needs
  // 2, a 1-channel LogSoftmax is identically 0), H or W not a positive multiple of 8. The modules are
  // built on the first successful Bind; a later Bind to another size keeps the weights.
  util::Status BindImpl(int image_height, int image_width, int num_points) override;
  util::Result<State> BeginImpl(const nn::NetworkInput& input) override;
  util::Status RunStageImpl(const std::string& stage, const nn::NetworkInput& input, State& state) override;

  ResNet34PspOptions options_;
  std::shared_ptr<ResNet34PspNet> net_;
  std::vector<nn::StageShape> stages_;
  int height_ = 0, width_ = 0;
};

}  // namespace posevote::backbones
