// head/keypoint_offsets [DFTr, FFB6D, PVN3D]: per-point segmentation logits, K keypoint offsets, the
// center offset and sigmoid confidences, from the fused features B×C×N (docs/references.md §1.5).
//
// Five independent heads, each a trunk of Conv1d(1×1, no bias) + BN + ReLU layers with `widths`
// (1024, 512, 128 in the reference; pt_utils.Seq(1664).conv1d(..., bn=True)) and a final linear
// Conv1d(1×1, with bias). `seg_widths`, `kp_widths` and `ctr_widths`, when not empty, replace
// `widths` for rgbd_seg_layer, kp_ofst_layer and ctr_ofst_layer ([PVN3D]'s keypoint head is
// 1024, 512, 256; docs/references.md §3.8); the score heads always use `widths`:
//   rgbd_seg_layer       → num_classes logits                     seg_logits  B×n_cls×N
//   kp_ofst_layer        → 3K, channels kp-major [kp0 xyz, kp1 xyz, ...]; view(B,K,3,N).permute
//   ctr_ofst_layer       → 3 (with `center`)
//   kp_ofst_score_layer  → K, sigmoid (with `confidence`)
//   ctr_ofst_score_layer → 1, sigmoid (with `center` and `confidence`)
// Output (posevote/nn/interfaces.h): offsets B×(K+1)×N×3 with the center as the last row (B×K×N×3
// without `center`), metric offsets point − keypoint (m); confidences B×(K+1)×N (B×K×N without
// `center`; undefined without `confidence`).
// Init as pt_utils: conv weights Kaiming-normal, conv biases 0, BN weight 1 and bias 0.
// Thread-safety: see posevote/nn/interfaces.h.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/nn/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::heads {

struct KeypointOffsetsOptions {
  int keypoints = 8;                           // K (without the center)
  bool center = true;                          // predict the center offset (the K+1-th field)
  bool confidence = true;                      // predict sigmoid confidences
  std::vector<int> widths = {1024, 512, 128};  // Conv1d+BN+ReLU widths of every head's trunk
  std::vector<int> seg_widths;                 // rgbd_seg_layer's widths instead of `widths` (empty: `widths`)
  std::vector<int> kp_widths;                  // kp_ofst_layer's (PVN3D: 1024, 512, 256)
  std::vector<int> ctr_widths;                 // ctr_ofst_layer's
  double final_init_gain = 0.01;               // × the kaiming init of each final 1×1 conv (1 = pt_utils)
};

config::OptionsSchema<KeypointOffsetsOptions> KeypointOffsetsSchema();

class KeypointOffsetsModuleImpl : public torch::nn::Module {
 public:
  KeypointOffsetsModuleImpl(std::int64_t in_channels, std::int64_t num_classes, const KeypointOffsetsOptions& options);
  // In training mode or with grad enabled: ForwardPerBranch. In eval mode without grad (no-grad or
  // inference mode): ForwardFused, unless a BatchNorm layer normalises with its input's own
  // statistics (in training mode, or without running statistics: predictor/learned `batchnorm:
  // frame`), which cannot be folded into the convolutions; then ForwardPerBranch.
  nn::VectorFieldHead::Output forward(const at::Tensor& fused);
  // The five heads one after another, as the reference runs them.
  nn::VectorFieldHead::Output ForwardPerBranch(const at::Tensor& fused);
  // The same function for inference (eval-mode BN, no autograd), computed faster: each BN folded
  // into its conv, layer 0 of all heads as one GEMM, the later trunk layers as one batched GEMM,
  // (per branch when the branches' widths differ), and the input channels that are constant over the points
  // (DenseFusion's average-pooled global feature, 1024 of its 1664 channels) multiplied once per sample instead of once
  // per point. Equals ForwardPerBranch up to float rounding (tests: fusion_test KeypointOffsetsHead.*). The folded
  // weights are recomputed from the parameters on every call (no stale cache).
  nn::VectorFieldHead::Output ForwardFused(const at::Tensor& fused);
  // The raw heads, for tests and weight mapping: B×C_out×N before reshapes and sigmoids.
  torch::nn::Sequential seg() const { return seg_; }
  torch::nn::Sequential keypoint_offsets() const { return kp_; }
  torch::nn::Sequential center_offset() const { return ctr_; }         // null without center
  torch::nn::Sequential keypoint_scores() const { return kp_score_; }  // null without confidence
  torch::nn::Sequential center_score() const { return ctr_score_; }    // null without both

 private:
  std::vector<torch::nn::Sequential> Branches() const;  // seg, kp, then ctr, kp_score, ctr_score if present
  // Every BatchNorm of the branches is in eval mode and normalises with its running statistics.
  bool CanFoldBatchNorm() const;
  std::vector<std::int64_t> OutChannels() const;        // per branch of Branches()
  nn::VectorFieldHead::Output Assemble(const std::vector<at::Tensor>& raw, std::int64_t batch,
                                       std::int64_t points) const;

  std::int64_t keypoints_;
  std::vector<std::vector<std::int64_t>> widths_;  // per branch of Branches()
  torch::nn::Sequential seg_{nullptr}, kp_{nullptr}, ctr_{nullptr}, kp_score_{nullptr}, ctr_score_{nullptr};
};
TORCH_MODULE(KeypointOffsetsModule);

class KeypointOffsetsHead final : public nn::VectorFieldHead {
 public:
  // kInvalidArgument with KeypointOffsetsSchema()'s message for options it refuses.
  static util::Result<std::unique_ptr<KeypointOffsetsHead>> Create(const KeypointOffsetsOptions& options);
  int num_keypoints() const override { return options_.keypoints; }
  std::shared_ptr<torch::nn::Module> module() const override;
  // labels, offsets, offset_magnitude, plus center / confidence as configured.
  std::vector<std::string> Provides() const override;
  KeypointOffsetsModule head() const { return module_; }

 private:
  // Errors: kInvalidArgument for bad options or non-positive in_channels / num_classes.
  util::Status BindImpl(int in_channels, int num_classes) override;
  explicit KeypointOffsetsHead(const KeypointOffsetsOptions& options);
  // fused: B×in_channels×N; kInvalidArgument for another shape.
  util::Result<Output> ForwardImpl(const at::Tensor& fused_features) override;
  KeypointOffsetsOptions options_;
  int in_channels_ = 0;
  KeypointOffsetsModule module_{nullptr};
};

}  // namespace posevote::heads
