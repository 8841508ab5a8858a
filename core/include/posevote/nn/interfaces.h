// The abstract interfaces of the learned plugin kinds (ARCHITECTURE §2): backbone, fusion,
// head. They live in libposevote_nn, the only core library that links LibTorch.
//
// Tensors follow the reference code's layouts: images B×C×H×W (RGB, float 0–255, no
// normalisation), point features B×C×N, per-point outputs B×C×N. Modules are used in eval mode
// under NoGradGuard for inference; Forward is not thread-safe with respect to a module in
// training mode (batch-norm statistics), and is safe from several threads in eval mode.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include <ATen/core/Tensor.h>

#include "posevote/plugin/plugin.h"

namespace posevote::nn {

// One stage's features of either branch, with the stage name used in configs ("ds0".."ds3",
// "up0".."up2", "final").
struct StageFeatures {
  std::string stage;
  at::Tensor features;  // B×C×H×W (image branch) or B×C×N (point branch)
};

// kind "backbone": image or point feature extractor, stage by stage so that fusion blocks can
// be inserted between stages.
class FeatureExtractor : public plugin::Plugin {
 public:
  static constexpr std::string_view kKind = "backbone";
  ~FeatureExtractor() override;
  // Names and channel counts of the stages, in execution order (checked at composition).
  virtual std::vector<std::string> StageNames() const = 0;
  virtual int StageChannels(const std::string& stage) const = 0;
};

// kind "fusion": exchanges information between one image stage and one point stage.
class FusionBlock : public plugin::Plugin {
 public:
  static constexpr std::string_view kKind = "fusion";
  ~FusionBlock() override;
  // Returns the updated (image, point) features; shapes are preserved.
  virtual std::pair<at::Tensor, at::Tensor> Fuse(const at::Tensor& image_features,
                                                 const at::Tensor& point_features) = 0;
};

// kind "head": fused per-point features → segmentation logits, K+1 offsets, confidences.
class VectorFieldHead : public plugin::Plugin {
 public:
  static constexpr std::string_view kKind = "head";
  ~VectorFieldHead() override;
  struct Output {
    at::Tensor seg_logits;   // B×(num_classes)×N
    at::Tensor offsets;      // B×(K+1)×N×3, offset = point − keypoint (m)
    at::Tensor confidences;  // B×(K+1)×N, sigmoid, in (0, 1)
  };
  virtual Output Forward(const at::Tensor& fused_features) = 0;
};

}  // namespace posevote::nn
