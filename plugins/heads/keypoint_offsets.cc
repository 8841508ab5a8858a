#include "heads/keypoint_offsets.h"

#include <cmath>
#include <stdexcept>

#include "heads/register.h"
#include "posevote/plugin/plugin.h"

namespace posevote::heads {

namespace tnn = torch::nn;

namespace {

// Conv1d+BN+ReLU for each width, then a linear Conv1d to `out` (pt_utils.Seq ... .conv1d(out)),
// whose kaiming-normal weights are scaled by `final_gain` (1 = pt_utils' init).
tnn::Sequential MakeHead(std::int64_t in_channels, const std::vector<int>& widths, std::int64_t out, double final_gain) {
  tnn::Sequential seq;
  std::int64_t channels = in_channels;
  torch::NoGradGuard no_grad;
  for (const int width : widths) {
    tnn::Conv1d conv(tnn::Conv1dOptions(channels, width, 1).bias(false));
    tnn::init::kaiming_normal_(conv->weight);
    seq->push_back(conv);
    seq->push_back(tnn::BatchNorm1d(width));
    seq->push_back(tnn::ReLU());
    channels = width;
  }
  tnn::Conv1d last(tnn::Conv1dOptions(channels, out, 1));
  tnn::init::kaiming_normal_(last->weight);
  last->weight.mul_(final_gain);
  last->bias.zero_();
  seq->push_back(last);
  return seq;
}

}  // namespace

util::Status KeypointOffsetsOptions::Validate() const {
  if (keypoints < 1) {
    return util::InvalidArgument("head/keypoint_offsets: keypoints must be >= 1, got " + std::to_string(keypoints));
  }
  for (std::size_t i = 0; i < widths.size(); ++i) {
    if (widths[i] < 1) {
      return util::InvalidArgument("head/keypoint_offsets: widths[" + std::to_string(i) + "] must be >= 1, got " +
                                   std::to_string(widths[i]));
    }
  }
  if (!(final_init_gain >= 0.0) || !std::isfinite(final_init_gain)) {
    return util::InvalidArgument("head/keypoint_offsets: final_init_gain must be finite and >= 0, got " +
                                 std::to_string(final_init_gain));
  }
  return util::Status::Ok();
}

config::OptionsSchema<KeypointOffsetsOptions> KeypointOffsetsSchema() {
  config::OptionsSchema<KeypointOffsetsOptions> schema;
  schema.Add("keypoints", &KeypointOffsetsOptions::keypoints).Min(1).Help("K keypoint fields, without the center (8)");
  schema.Add("center", &KeypointOffsetsOptions::center).Help("also predict the center offset (field K+1)");
  schema.Add("confidence", &KeypointOffsetsOptions::confidence).Help("also predict sigmoid confidences");
  schema.Add("widths", &KeypointOffsetsOptions::widths)
      .Min(1)
      .Help("Conv1d+BN+ReLU widths of each head's trunk before its linear 1x1 (1024, 512, 128)");
  schema.Add("final_init_gain", &KeypointOffsetsOptions::final_init_gain)
      .Range(0, 10)
      .Help("scale of the kaiming-normal init of each head's final 1x1 conv: 1 = the reference's pt_utils init "
            "(offsets start near 2 m), 0.01 starts offsets near 0 m and logits near uniform and trains "
            "several times faster from scratch (docs/training.md)");
  return schema;
}

KeypointOffsetsModuleImpl::KeypointOffsetsModuleImpl(std::int64_t in_channels, std::int64_t num_classes,
                                                     const KeypointOffsetsOptions& options)
    : keypoints_(options.keypoints) {
  seg_ = register_module("rgbd_seg_layer", MakeHead(in_channels, options.widths, num_classes, options.final_init_gain));
  kp_ = register_module("kp_ofst_layer", MakeHead(in_channels, options.widths, 3 * keypoints_, options.final_init_gain));
  if (options.center) ctr_ = register_module("ctr_ofst_layer", MakeHead(in_channels, options.widths, 3, options.final_init_gain));
  if (options.confidence) {
    kp_score_ = register_module("kp_ofst_score_layer", MakeHead(in_channels, options.widths, keypoints_, options.final_init_gain));
    if (options.center) ctr_score_ = register_module("ctr_ofst_score_layer", MakeHead(in_channels, options.widths, 1, options.final_init_gain));
  }
}

nn::VectorFieldHead::Output KeypointOffsetsModuleImpl::forward(const at::Tensor& fused) {
  const std::int64_t batch = fused.size(0), points = fused.size(2);
  nn::VectorFieldHead::Output out;
  out.seg_logits = seg_->forward(fused);
  // B×3K×N → B×K×3×N → B×K×N×3 (kp-major channels).
  at::Tensor offsets = kp_->forward(fused).view({batch, keypoints_, 3, points}).permute({0, 1, 3, 2});
  if (!ctr_.is_empty()) {
    offsets = at::cat({offsets, ctr_->forward(fused).view({batch, 1, 3, points}).permute({0, 1, 3, 2})}, 1);
  }
  out.offsets = offsets.contiguous();
  if (!kp_score_.is_empty()) {
    at::Tensor scores = kp_score_->forward(fused);  // B×K×N
    if (!ctr_score_.is_empty()) scores = at::cat({scores, ctr_score_->forward(fused)}, 1);
    out.confidences = torch::sigmoid(scores);
  }
  return out;
}

KeypointOffsetsHead::KeypointOffsetsHead(const KeypointOffsetsOptions& options) : options_(options) {}

util::Status KeypointOffsetsHead::Bind(int in_channels, int num_classes) {
  PV_RETURN_IF_ERROR(options_.Validate());
  if (in_channels < 1 || num_classes < 1) {
    return util::InvalidArgument("head/keypoint_offsets: needs in_channels >= 1 and num_classes >= 1, got " +
                                 std::to_string(in_channels) + " and " + std::to_string(num_classes));
  }
  module_ = KeypointOffsetsModule(in_channels, num_classes, options_);
  in_channels_ = in_channels;
  return util::Status::Ok();
}

nn::VectorFieldHead::Output KeypointOffsetsHead::Forward(const at::Tensor& fused_features) {
  PV_CHECK_MSG(!module_.is_empty(), "head/keypoint_offsets: Forward before Bind");
  if (!fused_features.defined() || fused_features.dim() != 3 || fused_features.size(1) != in_channels_) {
    throw std::invalid_argument(
        "head/keypoint_offsets: fused features must be B×" + std::to_string(in_channels_) + "×N, got " +
        (fused_features.defined() ? c10::str(fused_features.sizes()) : std::string("undefined")));
  }
  return module_->forward(fused_features);
}

std::shared_ptr<torch::nn::Module> KeypointOffsetsHead::module() const { return module_.ptr(); }

std::vector<std::string> KeypointOffsetsHead::Provides() const {
  std::vector<std::string> provides = {std::string(plugin::capability::kLabels),
                                       std::string(plugin::capability::kOffsets),
                                       std::string(plugin::capability::kOffsetMagnitude)};
  if (options_.center) provides.emplace_back(plugin::capability::kCenter);
  if (options_.confidence) provides.emplace_back(plugin::capability::kConfidence);
  return provides;
}

plugin::PluginInfo KeypointOffsetsPluginInfo() {
  return plugin::MakePluginInfo<KeypointOffsetsHead, KeypointOffsetsOptions>(
      "head/keypoint_offsets",
      "per-point segmentation logits, K keypoint and center offsets (m), sigmoid confidences [DFTr, FFB6D, PVN3D]",
      KeypointOffsetsSchema());
}

}  // namespace posevote::heads
