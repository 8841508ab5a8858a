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
tnn::Sequential MakeHead(std::int64_t in_channels, const std::vector<int>& widths, std::int64_t out,
                         double final_gain) {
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
      .Help(
          "scale of the kaiming-normal init of each head's final 1x1 conv: 1 = the reference's pt_utils init "
          "(offsets start near 2 m), 0.01 starts offsets near 0 m and logits near uniform and trains "
          "several times faster from scratch (docs/training.md)");
  return schema;
}

KeypointOffsetsModuleImpl::KeypointOffsetsModuleImpl(std::int64_t in_channels, std::int64_t num_classes,
                                                     const KeypointOffsetsOptions& options)
    : keypoints_(options.keypoints), widths_(options.widths.begin(), options.widths.end()) {
  seg_ = register_module("rgbd_seg_layer", MakeHead(in_channels, options.widths, num_classes, options.final_init_gain));
  kp_ =
      register_module("kp_ofst_layer", MakeHead(in_channels, options.widths, 3 * keypoints_, options.final_init_gain));
  if (options.center)
    ctr_ = register_module("ctr_ofst_layer", MakeHead(in_channels, options.widths, 3, options.final_init_gain));
  if (options.confidence) {
    kp_score_ = register_module("kp_ofst_score_layer",
                                MakeHead(in_channels, options.widths, keypoints_, options.final_init_gain));
    if (options.center)
      ctr_score_ =
          register_module("ctr_ofst_score_layer", MakeHead(in_channels, options.widths, 1, options.final_init_gain));
  }
}

std::vector<torch::nn::Sequential> KeypointOffsetsModuleImpl::Branches() const {
  std::vector<tnn::Sequential> branches = {seg_, kp_};
  for (const tnn::Sequential& branch : {ctr_, kp_score_, ctr_score_}) {
    if (!branch.is_empty()) branches.push_back(branch);
  }
  return branches;
}

nn::VectorFieldHead::Output KeypointOffsetsModuleImpl::Assemble(const std::vector<at::Tensor>& raw, std::int64_t batch,
                                                                std::int64_t points) const {
  // raw follows Branches(): seg, kp, [ctr], [kp_score], [ctr_score].
  std::size_t next = 2;
  nn::VectorFieldHead::Output out;
  out.seg_logits = raw[0];
  // B×3K×N → B×K×3×N → B×K×N×3 (kp-major channels).
  at::Tensor offsets = raw[1].view({batch, keypoints_, 3, points}).permute({0, 1, 3, 2});
  if (!ctr_.is_empty()) offsets = at::cat({offsets, raw[next++].view({batch, 1, 3, points}).permute({0, 1, 3, 2})}, 1);
  out.offsets = offsets.contiguous();
  if (!kp_score_.is_empty()) {
    at::Tensor scores = raw[next++];  // B×K×N
    if (!ctr_score_.is_empty()) scores = at::cat({scores, raw[next++]}, 1);
    out.confidences = torch::sigmoid(scores);
  }
  return out;
}

nn::VectorFieldHead::Output KeypointOffsetsModuleImpl::ForwardPerBranch(const at::Tensor& fused) {
  std::vector<at::Tensor> raw;
  for (tnn::Sequential branch : Branches()) raw.push_back(branch->forward(fused));
  return Assemble(raw, fused.size(0), fused.size(2));
}

namespace {

// Layer `layer` of every branch as one affine map, BN folded in: (W·diag(s))x + (β − μ·s) with
// s = γ/√(σ² + ε), the per-channel form torch's eval BatchNorm computes. The final layer is the
// plain conv (weight, bias).
struct FoldedLayer {
  at::Tensor weight;  // out×in
  at::Tensor bias;    // out
};

FoldedLayer Fold(tnn::Sequential branch, std::size_t layer, std::size_t trunk_layers) {
  const auto* conv = branch->ptr(3 * layer)->as<tnn::Conv1dImpl>();
  if (layer == trunk_layers) return {conv->weight.squeeze(2), conv->bias};
  const auto* bn = branch->ptr(3 * layer + 1)->as<tnn::BatchNorm1dImpl>();
  const at::Tensor scale = bn->weight / at::sqrt(bn->running_var + bn->options.eps());
  return {conv->weight.squeeze(2) * scale.unsqueeze(1), bn->bias - bn->running_mean * scale};
}

// Leading channels of x (B×C×N) before its longest suffix of channels that are constant over the
// points in every batch item (DenseFusion's average-pooled global feature is such a suffix).
// Scans from the last channel and stops at the first that varies (usually at its second point).
std::int64_t VaryingChannels(const at::Tensor& x) {
  const std::int64_t batch = x.size(0), channels = x.size(1), points = x.size(2);
  if (x.device().is_cpu() && x.scalar_type() == at::kFloat && x.is_contiguous()) {
    const float* data = x.data_ptr<float>();
    std::int64_t varying = channels;
    for (; varying > 0; --varying) {
      bool constant = true;
      for (std::int64_t b = 0; b < batch && constant; ++b) {
        const float* row = data + (b * channels + varying - 1) * points;
        for (std::int64_t n = 1; n < points && constant; ++n) constant = row[n] == row[0];
      }
      if (!constant) break;
    }
    return varying;
  }
  const at::Tensor constant = (x == x.narrow(2, 0, 1)).all(2).all(0).to(at::kCPU);  // C
  const auto flags = constant.accessor<bool, 1>();
  std::int64_t varying = channels;
  while (varying > 0 && flags[varying - 1]) --varying;
  return varying;
}

}  // namespace

nn::VectorFieldHead::Output KeypointOffsetsModuleImpl::ForwardFused(const at::Tensor& fused) {
  const std::int64_t batch = fused.size(0), channels = fused.size(1), points = fused.size(2);
  const std::vector<tnn::Sequential> branches = Branches();
  const std::size_t trunk_layers = widths_.size();
  const auto groups = static_cast<std::int64_t>(branches.size());
  // layers[l]: layer l of every branch, folded; layer 0 concatenated (R×C, R), the later ones
  // stacked (G×w_l×w_{l−1}, G×w_l×1), the final one kept per branch (widths differ).
  std::vector<FoldedLayer> layers;
  for (std::size_t layer = 0; layer <= trunk_layers; ++layer) {
    std::vector<at::Tensor> weights, biases;
    for (const tnn::Sequential& branch : branches) {
      FoldedLayer folded = Fold(branch, layer, trunk_layers);
      weights.push_back(std::move(folded.weight));
      biases.push_back(std::move(folded.bias));
    }
    if (layer == 0) {
      layers.push_back({at::cat(weights, 0), at::cat(biases, 0)});
    } else if (layer < trunk_layers) {
      layers.push_back({at::stack(weights), at::stack(biases).unsqueeze(2)});
    } else {
      for (std::size_t g = 0; g < branches.size(); ++g) layers.push_back({weights[g], biases[g].unsqueeze(1)});
    }
  }
  const std::int64_t varying = VaryingChannels(fused);
  const at::Tensor w0_varying = layers[0].weight.narrow(1, 0, varying);
  const at::Tensor w0_constant = layers[0].weight.narrow(1, varying, channels - varying);

  std::vector<std::vector<at::Tensor>> raw(branches.size());  // [branch][batch item]: out×N
  for (std::int64_t b = 0; b < batch; ++b) {
    const at::Tensor x = fused[b];  // C×N
    // Layer 0 of all branches as one GEMM over the varying channels; the constant channels add
    // W_c·x_c (one matrix-vector product) to the bias.
    at::Tensor bias = layers[0].bias;
    if (varying < channels) bias = at::addmv(bias, w0_constant, x.narrow(0, varying, channels - varying).select(1, 0));
    at::Tensor h = at::addmm(bias.unsqueeze(1), w0_varying, x.narrow(0, 0, varying));  // R×N
    if (trunk_layers == 0) {
      const std::vector<at::Tensor> parts = h.split_with_sizes(OutChannels(), 0);
      for (std::size_t g = 0; g < parts.size(); ++g) raw[g].push_back(parts[g]);
      continue;
    }
    h.relu_();
    for (std::size_t layer = 1; layer < trunk_layers; ++layer) {  // G×w×N, one batched GEMM
      h = at::baddbmm(layers[layer].bias, layers[layer].weight, h.view({groups, widths_[layer - 1], points}));
      h.relu_();
    }
    h = h.view({groups, widths_.back(), points});
    for (std::int64_t g = 0; g < groups; ++g) {
      const FoldedLayer& last = layers[trunk_layers + static_cast<std::size_t>(g)];
      raw[static_cast<std::size_t>(g)].push_back(at::addmm(last.bias, last.weight, h[g]));
    }
  }
  std::vector<at::Tensor> stacked;
  for (const std::vector<at::Tensor>& per_item : raw) {
    stacked.push_back(per_item.size() == 1 ? per_item.front().unsqueeze(0) : at::stack(per_item));
  }
  return Assemble(stacked, batch, points);
}

std::vector<std::int64_t> KeypointOffsetsModuleImpl::OutChannels() const {
  std::vector<std::int64_t> out;
  for (tnn::Sequential branch : Branches()) {
    out.push_back(branch->ptr(branch->size() - 1)->as<tnn::Conv1dImpl>()->options.out_channels());
  }
  return out;
}

nn::VectorFieldHead::Output KeypointOffsetsModuleImpl::forward(const at::Tensor& fused) {
  if (is_training() || at::GradMode::is_enabled()) return ForwardPerBranch(fused);
  return ForwardFused(fused);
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
