#include "posevote/nn/conv.h"
#include "fusion/dftr.h"

#include <ATen/autocast_mode.h>

#include <algorithm>
#include <vector>

#include "fusion/register.h"

namespace posevote::fusion {

namespace tnn = torch::nn;

namespace {

// Whether a forward may write into its own fresh intermediates: no autograd graph to keep them
// for, and no autocast (whose products come out in bfloat16 while the residuals stay float32).
bool InPlaceAllowed() { return !at::GradMode::is_enabled() && !at::autocast::is_cpu_enabled(); }

// ChunkedAttention without autograd, dropout or autocast: one score buffer of `step` rows × T,
// reused for every chunk and every leading index (head), filled by a matrix product, turned into
// probabilities in place and multiplied into the output's rows directly. The same products and
// softmax as the graph path, on the same operands (2-D views, no copies), so the same values; but
// no fresh B×h×chunk×T scores and probabilities per chunk (at up0, 2 × 159 MB each time, each one
// a new mmap page-faulted in), and no concatenation of the chunks. A 4-D q (B×h×M×d, SplitHeads)
// gets its output in B×M×h×d memory, so that MergeHeads' reshape is a view.
at::Tensor InferenceAttention(const at::Tensor& q_scaled, const at::Tensor& k, const at::Tensor& v,
                              std::int64_t step) {
  const std::int64_t rows = q_scaled.size(-2), keys = k.size(-2), width = v.size(-1);
  std::vector<std::int64_t> out_sizes = q_scaled.sizes().vec();
  out_sizes.back() = width;
  at::Tensor out = q_scaled.dim() == 4
                       ? at::empty({out_sizes[0], rows, out_sizes[1], width}, q_scaled.options()).permute({0, 2, 1, 3})
                       : at::empty(out_sizes, q_scaled.options());
  at::Tensor scores = at::empty({step, keys}, q_scaled.options());
  std::int64_t groups = 1;
  for (std::int64_t d = 0; d + 2 < q_scaled.dim(); ++d) groups *= q_scaled.size(d);
  for (std::int64_t g = 0; g < groups; ++g) {
    at::Tensor qg = q_scaled, kg = k, vg = v, og = out;
    std::int64_t rest = g;
    for (std::int64_t d = q_scaled.dim() - 3; d >= 0; --d) {  // the last leading dim varies fastest
      const std::int64_t index = rest % q_scaled.size(d);
      rest /= q_scaled.size(d);
      qg = qg.select(d, index);
      kg = kg.select(d, index);
      vg = vg.select(d, index);
      og = og.select(d, index);
    }
    const at::Tensor keys_t = kg.t();
    for (std::int64_t start = 0; start < rows; start += step) {
      const std::int64_t len = std::min(step, rows - start);
      at::Tensor block = scores.narrow(0, 0, len);
      at::mm_out(block, qg.narrow(0, start, len), keys_t);
      at::_softmax_out(block, block, -1, /*half_to_float=*/false);  // row-wise, in place
      at::Tensor out_rows = og.narrow(0, start, len);
      at::mm_out(out_rows, block, vg);
    }
  }
  return out;
}

}  // namespace

at::Tensor ChunkedAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v, double scale,
                            std::int64_t chunk_rows, double dropout, bool training) {
  TORCH_CHECK(q.dim() >= 2 && k.dim() == q.dim() && v.dim() == q.dim(), "ChunkedAttention: q, k, v of equal rank >= 2");
  const std::int64_t rows = q.size(-2);
  const std::int64_t step = (chunk_rows <= 0 || chunk_rows >= rows) ? rows : chunk_rows;
  const at::Tensor q_scaled = q * scale;
  const bool graph = at::GradMode::is_enabled() && (q.requires_grad() || k.requires_grad() || v.requires_grad());
  const bool same_leading = q.sizes().slice(0, q.dim() - 2) == k.sizes().slice(0, k.dim() - 2) &&
                            k.sizes().slice(0, k.dim() - 2) == v.sizes().slice(0, v.dim() - 2);
  if (!graph && !at::autocast::is_cpu_enabled() && !(training && dropout > 0.0) && same_leading && rows > 0 &&
      k.size(-2) > 0 && q.scalar_type() == k.scalar_type() && k.scalar_type() == v.scalar_type()) {
    return InferenceAttention(q_scaled, k, v, step);
  }
  const at::Tensor keys_t = k.transpose(-2, -1);
  std::vector<at::Tensor> parts;
  parts.reserve(static_cast<std::size_t>((rows + step - 1) / std::max<std::int64_t>(step, 1)));
  for (std::int64_t start = 0; start < rows; start += step) {
    const std::int64_t len = std::min(step, rows - start);
    // One chunk of score rows, each with its complete softmax over all T keys: exact.
    at::Tensor probs = at::softmax(at::matmul(q_scaled.narrow(-2, start, len), keys_t), -1);
    if (training && dropout > 0.0) probs = at::dropout(probs, dropout, /*train=*/true);
    parts.push_back(at::matmul(probs, v));
  }
  return parts.size() == 1 ? parts.front() : at::cat(parts, -2);
}

namespace {

// Splits B×T×D into B×h×T×(D/h).
at::Tensor SplitHeads(const at::Tensor& x, std::int64_t heads) {
  const std::int64_t b = x.size(0), t = x.size(1), d = x.size(2);
  return x.view({b, t, heads, d / heads}).permute({0, 2, 1, 3});
}

// B×h×T×d → B×T×(h·d).
at::Tensor MergeHeads(const at::Tensor& x) {
  const std::int64_t b = x.size(0), h = x.size(1), t = x.size(2), d = x.size(3);
  return x.permute({0, 2, 1, 3}).reshape({b, t, h * d});
}

// DFTr.py's _init_weights for every Linear and LayerNorm under `module`.
void InitTransformerWeights(tnn::Module& module) {
  torch::NoGradGuard no_grad;
  for (const auto& child : module.modules(/*include_self=*/false)) {
    if (auto* linear = child->as<tnn::Linear>()) {
      linear->weight.normal_(0.0, 0.02);
      if (linear->bias.defined()) linear->bias.zero_();
    } else if (auto* norm = child->as<tnn::LayerNorm>()) {
      norm->weight.fill_(1.0);
      norm->bias.zero_();
    }
  }
}

}  // namespace

std::string StageLabel(std::string_view key, const nn::StageShape& shape) {
  return std::string(key) + " at stage '" + shape.stage + "'";
}

std::string ShapeText(const at::Tensor& t) {
  if (!t.defined()) return "undefined";
  std::string text;
  for (std::int64_t i = 0; i < t.dim(); ++i) text += (i ? "×" : "") + std::to_string(t.size(i));
  return text;
}

ConvBnReluImpl::ConvBnReluImpl(std::int64_t in_channels, std::int64_t out_channels)
    : conv_(register_module("conv", tnn::Conv2d(tnn::Conv2dOptions(in_channels, out_channels, 1).bias(false)))),
      bn_(register_module("bn", nn::SyncBatchNorm2d(out_channels))) {
  torch::NoGradGuard no_grad;
  tnn::init::kaiming_normal_(conv_->weight);
}

at::Tensor ConvBnReluImpl::forward(const at::Tensor& x) { return torch::relu(bn_(nn::Conv(*conv_, x))); }

GlobalCrossAttentionImpl::GlobalCrossAttentionImpl(std::int64_t dim, std::int64_t heads, double dropout)
    : heads_(heads),
      dropout_(dropout),
      wq_(register_module("wq", tnn::Linear(tnn::LinearOptions(dim, dim).bias(false)))),
      wk_(register_module("wk", tnn::Linear(tnn::LinearOptions(dim, dim).bias(false)))),
      wv_(register_module("wv", tnn::Linear(tnn::LinearOptions(dim, dim).bias(false)))),
      proj_(register_module("proj", tnn::Linear(dim, dim))) {}

GlobalCrossAttentionImpl::Output GlobalCrossAttentionImpl::forward(const at::Tensor& query_tokens,
                                                                   const at::Tensor& kv_tokens) {
  const std::int64_t batch = kv_tokens.size(0), dim = kv_tokens.size(1);
  Output out;
  out.global = std::get<0>(query_tokens.max(2));                          // B×D
  const at::Tensor kv = kv_tokens.transpose(1, 2);                        // B×N_kv×D
  const at::Tensor q = SplitHeads(wq_(out.global).unsqueeze(1), heads_);  // B×h×1×d
  const at::Tensor k = SplitHeads(wk_(kv), heads_);
  const at::Tensor v = SplitHeads(wv_(kv), heads_);
  const double scale = 1.0 / std::sqrt(static_cast<double>(dim / heads_));
  const at::Tensor attended = ChunkedAttention(q, k, v, scale, 0, dropout_, is_training());
  out.update = torch::dropout(proj_(MergeHeads(attended).view({batch, dim})), dropout_, is_training());
  return out;
}

ChunkedSelfAttentionImpl::ChunkedSelfAttentionImpl(std::int64_t dim, std::int64_t heads, double dropout,
                                                   std::int64_t chunk_rows)
    : heads_(heads),
      dropout_(dropout),
      chunk_rows_(chunk_rows),
      que_proj_(register_module("que_proj", tnn::Linear(dim, dim))),
      key_proj_(register_module("key_proj", tnn::Linear(dim, dim))),
      val_proj_(register_module("val_proj", tnn::Linear(dim, dim))),
      out_proj_(register_module("out_proj", tnn::Linear(dim, dim))) {}

at::Tensor ChunkedSelfAttentionImpl::forward(const at::Tensor& x) {
  const at::Tensor q = SplitHeads(que_proj_(x), heads_);
  const at::Tensor k = SplitHeads(key_proj_(x), heads_);
  const at::Tensor v = SplitHeads(val_proj_(x), heads_);
  const double scale = 1.0 / std::sqrt(static_cast<double>(x.size(2) / heads_));
  const at::Tensor attended = ChunkedAttention(q, k, v, scale, chunk_rows_, dropout_, is_training());
  return torch::dropout(out_proj_(MergeHeads(attended)), dropout_, is_training());
}

TransformerLayerImpl::TransformerLayerImpl(std::int64_t dim, std::int64_t heads, std::int64_t mlp_ratio, double dropout,
                                           std::int64_t chunk_rows)
    : ln_input_(register_module("ln_input", tnn::LayerNorm(tnn::LayerNormOptions({dim})))),
      ln_output_(register_module("ln_output", tnn::LayerNorm(tnn::LayerNormOptions({dim})))),
      sa_(register_module("sa", ChunkedSelfAttention(dim, heads, dropout, chunk_rows))),
      mlp_(register_module("mlp", tnn::Sequential(tnn::Linear(dim, mlp_ratio * dim), tnn::GELU(),
                                                  tnn::Linear(mlp_ratio * dim, dim), tnn::Dropout(dropout)))) {}

at::Tensor TransformerLayerImpl::forward(const at::Tensor& x) {
  if (!InPlaceAllowed()) {
    at::Tensor y = x + sa_(ln_input_(x));
    return y + mlp_->forward(ln_output_(y));
  }
  // Without autograd (and autocast) the residuals go into the branches' fresh outputs (the same sums).
  at::Tensor y = sa_(ln_input_(x)).add_(x);
  return mlp_->forward(ln_output_(y)).add_(y);
}

DftrBlockImpl::DftrBlockImpl(const DftrBlockConfig& config) : config_(config) {
  TORCH_CHECK(config.dim > 0 && config.heads > 0 && config.dim % config.heads == 0,
              "DftrBlock: dim must be a positive multiple of heads");
  TORCH_CHECK(config.image_tokens > 0 && config.point_tokens > 0, "DftrBlock: token counts must be positive");
  pre_p2r_attn_ = register_module("pre_p2r_attn", GlobalCrossAttention(config.dim, config.heads, config.dropout));
  pre_r2p_attn_ = register_module("pre_r2p_attn", GlobalCrossAttention(config.dim, config.heads, config.dropout));
  pos_emb_ = register_parameter("pos_emb", torch::zeros({1, config.image_tokens + config.point_tokens, config.dim}));
  trans_blocks_ = register_module("trans_blocks", tnn::ModuleList());
  for (std::int64_t i = 0; i < config.layers; ++i) {
    trans_blocks_->push_back(
        TransformerLayer(config.dim, config.heads, config.mlp_ratio, config.dropout, config.attention_chunk));
  }
  ln_f_ = register_module("ln_f", tnn::LayerNorm(tnn::LayerNormOptions({config.dim})));
  InitTransformerWeights(*this);
}

std::pair<at::Tensor, at::Tensor> DftrBlockImpl::CrossAttend(const at::Tensor& rgb, const at::Tensor& points) {
  const bool released = config_.variant == DftrVariant::kReleased;
  // Per-sample vectors B×D broadcast over the tokens (B×D×1).
  const auto p2r = pre_p2r_attn_(rgb, points);
  const at::Tensor rgb_out =
      released ? (p2r.global + p2r.update).unsqueeze(2).expand_as(rgb) : rgb + p2r.update.unsqueeze(2);
  const auto r2p = pre_r2p_attn_(points, rgb_out);
  const at::Tensor points_out =
      released ? (r2p.global + r2p.update).unsqueeze(2).expand_as(points) : points + r2p.update.unsqueeze(2);
  return {rgb_out, points_out};
}

std::pair<at::Tensor, at::Tensor> DftrBlockImpl::forward(const at::Tensor& rgb, const at::Tensor& points) {
  TORCH_CHECK(rgb.dim() == 3 && points.dim() == 3 && rgb.size(1) == config_.dim && points.size(1) == config_.dim &&
                  rgb.size(2) == config_.image_tokens && points.size(2) == config_.point_tokens,
              "DftrBlock: expected B×", config_.dim, "×", config_.image_tokens, " and B×", config_.dim, "×",
              config_.point_tokens, ", got ", rgb.sizes(), " and ", points.sizes());
  const auto [rgb_att, points_att] = CrossAttend(rgb, points);
  at::Tensor x = at::cat({rgb_att.transpose(1, 2), points_att.transpose(1, 2)}, 1);  // B×T×D, one copy
  x = torch::dropout(InPlaceAllowed() ? x.add_(pos_emb_) : x + pos_emb_, config_.dropout, is_training());
  for (const auto& layer : *trans_blocks_) x = layer->as<TransformerLayerImpl>()->forward(x);
  x = ln_f_(x).transpose(1, 2);  // B×D×T
  return {x.narrow(2, 0, config_.image_tokens).contiguous(),
          x.narrow(2, config_.image_tokens, config_.point_tokens).contiguous()};
}

void DftrBlockImpl::set_attention_chunk(std::int64_t rows) {
  config_.attention_chunk = rows;
  for (const auto& layer : *trans_blocks_) layer->as<TransformerLayerImpl>()->attention()->set_chunk_rows(rows);
}

DftrWrapperImpl::DftrWrapperImpl(std::int64_t image_channels, std::int64_t point_channels,
                                 const DftrBlockConfig& config)
    : rgb_pre_(register_module("rgb_pre", ConvBnRelu(image_channels, config.dim))),
      point_pre_(register_module("point_pre", ConvBnRelu(point_channels, config.dim))),
      dftr_(register_module("dftr", DftrBlock(config))),
      rgb_post_(register_module("rgb_post", ConvBnRelu(config.dim, image_channels))),
      point_post_(register_module("point_post", ConvBnRelu(config.dim, point_channels))) {}

std::pair<at::Tensor, at::Tensor> DftrWrapperImpl::forward(const at::Tensor& image, const at::Tensor& points) {
  const std::int64_t batch = image.size(0), height = image.size(2), width = image.size(3);
  const std::int64_t dim = dftr_->config().dim;
  const at::Tensor rgb_tokens = rgb_pre_(image).flatten(2);                    // B×D×(H·W)
  const at::Tensor point_tokens = point_pre_(points.unsqueeze(3)).squeeze(3);  // B×D×N
  const auto [rgb_fused, points_fused] = dftr_(rgb_tokens, point_tokens);
  at::Tensor image_out = image + rgb_post_(rgb_fused.view({batch, dim, height, width}));
  at::Tensor points_out = points + point_post_(points_fused.unsqueeze(3)).squeeze(3);
  return {image_out, points_out};
}


config::OptionsSchema<DftrOptions> DftrSchema() {
  config::OptionsSchema<DftrOptions> schema;
  schema.Add("dim", &DftrOptions::dim).Min(1).Help("token width D (DFTr: 2048 at ds3, 512 at up0)");
  schema.Add("heads", &DftrOptions::heads).Min(1).Help("attention heads (2 in DFTr's code); must divide dim");
  schema.Rule("heads divides dim", {"heads", "dim"}, [](const DftrOptions& o) {
    return o.dim % o.heads == 0 ? std::string()
                                : "heads (" + std::to_string(o.heads) + ") must divide dim (" + std::to_string(o.dim) + ")";
  });
  schema.Add("layers", &DftrOptions::layers).Min(0).Help("pre-LN transformer layers (1 in DFTr's code)");
  schema.Add("mlp_ratio", &DftrOptions::mlp_ratio).Min(1).Help("MLP hidden width / dim (block_exp, 2)");
  schema.Add("dropout", &DftrOptions::dropout).Range(0.0, 0.999).Help("every dropout of the block (0.1)");
  schema.Add("variant", &DftrOptions::variant)
      .Choices({{"paper", DftrVariant::kPaper}, {"released", DftrVariant::kReleased}})
      .Help("paper: F_r + z on every token; released: every token = max-pooled g + z (DFTr.py)");
  schema.Add("attention_chunk", &DftrOptions::attention_chunk)
      .Min(0)
      .Help("query rows per self-attention chunk (bounds the score matrix); 0 = unchunked");
  return schema;
}

util::Result<std::unique_ptr<DftrFusion>> DftrFusion::Create(const DftrOptions& options) {
  PV_RETURN_IF_ERROR(DftrSchema().Validate(options, "fusion/dftr"));
  return std::unique_ptr<DftrFusion>(new DftrFusion(options));
}

DftrFusion::DftrFusion(const DftrOptions& options) : options_(options) {}

util::Result<nn::StageShape> DftrFusion::BindImpl(const nn::StageShape& input) {
  const std::string label = StageLabel("fusion/dftr", input);
  if (input.image_channels < 1 || input.point_channels < 1) {
    return util::FailedPrecondition(label + ": needs both branches, got " + std::to_string(input.image_channels) +
                                    " image and " + std::to_string(input.point_channels) + " point channels");
  }
  if (input.image_height < 1 || input.image_width < 1 || input.num_points < 1) {
    return util::FailedPrecondition(label + ": the positional embedding needs positive token counts, got " +
                                    std::to_string(input.image_height) + "×" + std::to_string(input.image_width) +
                                    " pixels and " + std::to_string(input.num_points) + " points");
  }
  DftrBlockConfig block;
  block.dim = options_.dim;
  block.heads = options_.heads;
  block.layers = options_.layers;
  block.mlp_ratio = options_.mlp_ratio;
  block.dropout = options_.dropout;
  block.variant = options_.variant;
  block.attention_chunk = options_.attention_chunk;
  block.image_tokens = static_cast<std::int64_t>(input.image_height) * input.image_width;
  block.point_tokens = input.num_points;
  wrapper_ = DftrWrapper(input.image_channels, input.point_channels, block);
  bound_ = input;
  return input;
}

util::Result<std::pair<at::Tensor, at::Tensor>> DftrFusion::FuseImpl(const at::Tensor& image_features,
                                                                     const at::Tensor& point_features,
                                                                     const nn::NetworkInput& /*input*/) {
  PV_CHECK_MSG(!wrapper_.is_empty(), "fusion/dftr: Fuse before Bind");
  const bool image_ok = image_features.defined() && image_features.dim() == 4 &&
                        image_features.size(1) == bound_.image_channels &&
                        image_features.size(2) == bound_.image_height && image_features.size(3) == bound_.image_width;
  const bool points_ok =
      point_features.defined() && point_features.dim() == 3 && point_features.size(1) == bound_.point_channels &&
      point_features.size(2) == bound_.num_points && (!image_ok || point_features.size(0) == image_features.size(0));
  if (!image_ok || !points_ok) {
    return util::InvalidArgument(StageLabel("fusion/dftr", bound_) + ": bound to image features B×" +
                                 std::to_string(bound_.image_channels) + "×" + std::to_string(bound_.image_height) +
                                 "×" + std::to_string(bound_.image_width) + " and point features B×" +
                                 std::to_string(bound_.point_channels) + "×" + std::to_string(bound_.num_points) +
                                 " (the positional embedding has " +
                                 std::to_string(bound_.image_height * bound_.image_width + bound_.num_points) +
                                 " tokens), got " + ShapeText(image_features) + " and " + ShapeText(point_features));
  }
  return wrapper_->forward(image_features, point_features);
}

std::shared_ptr<torch::nn::Module> DftrFusion::module() const { return wrapper_.ptr(); }

plugin::PluginInfo DftrPluginInfo() {
  return plugin::MakePluginInfo<DftrFusion, DftrOptions>(
      "fusion/dftr",
      "Deep Fusion Transformer block with residual Conv+BN+ReLU wrapper: global cross-attention both ways, "
      "positional embedding, chunked pre-LN self-attention [DFTr]",
      DftrSchema());
}

}  // namespace posevote::fusion
