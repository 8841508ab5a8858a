#include "heads/keypoint_offsets.h"

#include <cmath>

#include "heads/register.h"
#include "posevote/nn/conv.h"
#include "posevote/nn/sync_batch_norm.h"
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
    seq->push_back(nn::SyncBatchNorm1d(width));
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


config::OptionsSchema<KeypointOffsetsOptions> KeypointOffsetsSchema() {
  config::OptionsSchema<KeypointOffsetsOptions> schema;
  schema.Add("keypoints", &KeypointOffsetsOptions::keypoints).Min(1).Help("K keypoint fields, without the center (8)");
  schema.Add("center", &KeypointOffsetsOptions::center).Help("also predict the center offset (field K+1)");
  schema.Add("confidence", &KeypointOffsetsOptions::confidence).Help("also predict sigmoid confidences");
  schema.Add("widths", &KeypointOffsetsOptions::widths)
      .Min(1)
      .Help("Conv1d+BN+ReLU widths of each head's trunk before its linear 1x1 (1024, 512, 128)");
  schema.Add("seg_widths", &KeypointOffsetsOptions::seg_widths)
      .Min(1)
      .Help("the segmentation head's widths instead of `widths` (empty = `widths`)");
  schema.Add("kp_widths", &KeypointOffsetsOptions::kp_widths)
      .Min(1)
      .Help("the keypoint offset head's widths instead of `widths` (empty = `widths`; PVN3D: 1024, 512, 256)");
  schema.Add("ctr_widths", &KeypointOffsetsOptions::ctr_widths)
      .Min(1)
      .Help("the center offset head's widths instead of `widths` (empty = `widths`)");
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
    : keypoints_(options.keypoints) {
  const double gain = options.final_init_gain;
  auto pick = [&](const std::vector<int>& own) -> const std::vector<int>& {
    return own.empty() ? options.widths : own;
  };
  auto add = [&](const char* name, const std::vector<int>& widths, std::int64_t out) {
    widths_.emplace_back(widths.begin(), widths.end());
    return register_module(name, MakeHead(in_channels, widths, out, gain));
  };
  // The order of Branches(): seg, kp, ctr, kp_score, ctr_score.
  seg_ = add("rgbd_seg_layer", pick(options.seg_widths), num_classes);
  kp_ = add("kp_ofst_layer", pick(options.kp_widths), 3 * keypoints_);
  if (options.center) ctr_ = add("ctr_ofst_layer", pick(options.ctr_widths), 3);
  if (options.confidence) {
    kp_score_ = add("kp_ofst_score_layer", options.widths, keypoints_);
    if (options.center) ctr_score_ = add("ctr_ofst_score_layer", options.widths, 1);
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
  for (tnn::Sequential branch : Branches()) raw.push_back(nn::ForwardSequential(*branch, fused));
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
  const std::size_t groups = branches.size();
  // The later trunk layers run as one batched GEMM when every branch has the same widths.
  bool uniform = true;
  for (const std::vector<std::int64_t>& w : widths_) uniform = uniform && w == widths_.front();
  // Layer 0 of every branch, folded and concatenated (R×C, R); rows per branch (width or output).
  std::vector<at::Tensor> w0, b0;
  std::vector<std::int64_t> rows0;
  // later[g][l − 1]: layer l ≥ 1 of branch g, folded, the last one the plain final conv.
  std::vector<std::vector<FoldedLayer>> later(groups);
  for (std::size_t g = 0; g < groups; ++g) {
    const std::size_t trunk = widths_[g].size();
    FoldedLayer first = Fold(branches[g], 0, trunk);
    rows0.push_back(first.weight.size(0));
    w0.push_back(std::move(first.weight));
    b0.push_back(std::move(first.bias));
    for (std::size_t layer = 1; layer <= trunk; ++layer) {
      FoldedLayer folded = Fold(branches[g], layer, trunk);
      folded.bias = folded.bias.unsqueeze(1);
      later[g].push_back(std::move(folded));
    }
  }
  const at::Tensor weight0 = at::cat(w0, 0), bias0 = at::cat(b0, 0);
  // Uniform: layers 1..trunk−1 stacked (G×w_l×w_{l−1}, G×w_l×1).
  std::vector<FoldedLayer> stacked_layers;
  const std::size_t trunk_layers = widths_.front().size();
  if (uniform) {
    for (std::size_t layer = 1; layer < trunk_layers; ++layer) {
      std::vector<at::Tensor> weights, biases;
      for (std::size_t g = 0; g < groups; ++g) {
        weights.push_back(later[g][layer - 1].weight);
        biases.push_back(later[g][layer - 1].bias);
      }
      stacked_layers.push_back({at::stack(weights), at::stack(biases)});
    }
  }
  const std::int64_t varying = VaryingChannels(fused);
  const at::Tensor w0_varying = weight0.narrow(1, 0, varying);
  const at::Tensor w0_constant = weight0.narrow(1, varying, channels - varying);

  std::vector<std::vector<at::Tensor>> raw(groups);  // [branch][batch item]: out×N
  for (std::int64_t b = 0; b < batch; ++b) {
    const at::Tensor x = fused[b];  // C×N
    // Layer 0 of all branches as one GEMM over the varying channels; the constant channels add
    // W_c·x_c (one matrix-vector product) to the bias.
    at::Tensor bias = bias0;
    // (addmv is not on autocast's list: under bf16 autocast `x` is bfloat16, the folded weights float.)
    if (varying < channels) {
      bias = at::addmv(bias, w0_constant, x.narrow(0, varying, channels - varying).select(1, 0).to(w0_constant.scalar_type()));
    }
    at::Tensor h = at::addmm(bias.unsqueeze(1), w0_varying, x.narrow(0, 0, varying));  // R×N
    if (uniform && trunk_layers > 0) {
      h.relu_();
      for (std::size_t layer = 1; layer < trunk_layers; ++layer) {  // G×w×N, one batched GEMM
        const FoldedLayer& l = stacked_layers[layer - 1];
        h = at::baddbmm(l.bias, l.weight, h.view({static_cast<std::int64_t>(groups), widths_[0][layer - 1], points}));
        h.relu_();
      }
      h = h.view({static_cast<std::int64_t>(groups), widths_[0].back(), points});
      for (std::size_t g = 0; g < groups; ++g) {
        const FoldedLayer& last = later[g].back();
        raw[g].push_back(at::addmm(last.bias, last.weight, h[static_cast<std::int64_t>(g)]));
      }
      continue;
    }
    const std::vector<at::Tensor> parts = h.split_with_sizes(rows0, 0);
    for (std::size_t g = 0; g < groups; ++g) {
      at::Tensor y = parts[g];
      for (const FoldedLayer& l : later[g]) y = at::addmm(l.bias, l.weight, y.relu());
      raw[g].push_back(y);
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

bool KeypointOffsetsModuleImpl::CanFoldBatchNorm() const {
  for (const tnn::Sequential& branch : Branches()) {
    for (const auto& m : branch->children()) {
      const auto* bn = m->as<tnn::BatchNorm1dImpl>();
      if (bn != nullptr && (bn->is_training() || !bn->options.track_running_stats() || !bn->running_mean.defined())) {
        return false;
      }
    }
  }
  return true;
}

nn::VectorFieldHead::Output KeypointOffsetsModuleImpl::forward(const at::Tensor& fused) {
  if (is_training() || at::GradMode::is_enabled() || !CanFoldBatchNorm()) return ForwardPerBranch(fused);
  return ForwardFused(fused);
}

util::Result<std::unique_ptr<KeypointOffsetsHead>> KeypointOffsetsHead::Create(const KeypointOffsetsOptions& options) {
  PV_RETURN_IF_ERROR(KeypointOffsetsSchema().Validate(options, "head/keypoint_offsets"));
  return std::unique_ptr<KeypointOffsetsHead>(new KeypointOffsetsHead(options));
}

KeypointOffsetsHead::KeypointOffsetsHead(const KeypointOffsetsOptions& options) : options_(options) {}

util::Status KeypointOffsetsHead::BindImpl(int in_channels, int num_classes) {
  if (in_channels < 1 || num_classes < 1) {
    return util::InvalidArgument("head/keypoint_offsets: needs in_channels >= 1 and num_classes >= 1, got " +
                                 std::to_string(in_channels) + " and " + std::to_string(num_classes));
  }
  module_ = KeypointOffsetsModule(in_channels, num_classes, options_);
  in_channels_ = in_channels;
  return util::Status::Ok();
}

util::Result<nn::VectorFieldHead::Output> KeypointOffsetsHead::ForwardImpl(const at::Tensor& fused_features) {
  PV_CHECK_MSG(!module_.is_empty(), "head/keypoint_offsets: Forward before Bind");
  if (!fused_features.defined() || fused_features.dim() != 3 || fused_features.size(1) != in_channels_) {
    return util::InvalidArgument(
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
