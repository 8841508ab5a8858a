#include "backbones/randla.h"

#include <sstream>
#include <charconv>
#include <utility>

#include "backbones/cloud_colors.h"
#include "backbones/common.h"
#include "backbones/register.h"
#include "posevote/nn/conv.h"
#include "posevote/util/check.h"

namespace posevote::backbones {

namespace tnn = torch::nn;

namespace {

// pt_utils' BatchNorm wrapper (_BNBase): a module holding the BN as child "bn", with the RandLA
// pytorch_utils' eps 1e-6 and momentum 0.99 (torch's convention: the new batch statistics get
// weight 0.99).
template <typename Bn, typename BnOptions>
struct BnHolder : tnn::Module {
  explicit BnHolder(int64_t channels)
      : bn(register_module("bn", Bn(BnOptions(channels).eps(kBnEps).momentum(kBnMomentum)))) {}
  Bn bn;
};

// pt_utils' default activation of Conv1d/Conv2d.
torch::Tensor LeakyRelu(const torch::Tensor& x) { return torch::leaky_relu(x, kLeakySlope); }

// pt_utils.Conv1d(9, 8, bn=True): fc0.
struct Fc0Impl : tnn::Module {
  Fc0Impl(int64_t in_channels, int64_t out_channels)
      : conv(register_module("conv", tnn::Conv1d(tnn::Conv1dOptions(in_channels, out_channels, 1).bias(false)))) {
    bn = register_module("bn", std::make_shared<BnHolder<nn::SyncBatchNorm1d, tnn::BatchNorm1dOptions>>(out_channels))->bn;
    tnn::init::kaiming_normal_(conv->weight);
  }
  torch::Tensor forward(const torch::Tensor& x) { return LeakyRelu(bn(nn::Conv(*conv, x))); }
  tnn::Conv1d conv;
  nn::SyncBatchNorm1d bn{nullptr};
};
TORCH_MODULE(Fc0);

}  // namespace

torch::Tensor GatherNeighbours(const torch::Tensor& features, const torch::Tensor& neighbours) {
  const int64_t batch = neighbours.size(0), rows = neighbours.size(1), k = neighbours.size(2);
  const int64_t channels = features.size(1);
  const torch::Tensor index = neighbours.reshape({batch, 1, rows * k}).expand({batch, channels, rows * k});
  return torch::gather(features, 2, index).reshape({batch, channels, rows, k});
}

torch::Tensor RelativePositionEncoding(const torch::Tensor& xyz, const torch::Tensor& neighbours) {
  const int64_t k = neighbours.size(2);
  const torch::Tensor xyz_cn = xyz.permute({0, 2, 1});                       // B×3×N
  const torch::Tensor neighbour_xyz = GatherNeighbours(xyz_cn, neighbours);  // B×3×N×k
  const torch::Tensor xyz_tile = xyz_cn.unsqueeze(3).expand({-1, -1, -1, k});
  const torch::Tensor relative_xyz = xyz_tile - neighbour_xyz;
  const torch::Tensor relative_dis = torch::sqrt(torch::sum(torch::pow(relative_xyz, 2), 1, /*keepdim=*/true));
  return torch::cat({relative_dis, relative_xyz, xyz_tile, neighbour_xyz}, 1);
}

torch::Tensor MaxPoolNeighbours(const torch::Tensor& features, const torch::Tensor& pool) {
  return std::get<0>(GatherNeighbours(features, pool).max(3));
}

torch::Tensor NearestInterpolation(const torch::Tensor& features, const torch::Tensor& interp) {
  return GatherNeighbours(features, interp).squeeze(3);
}

SharedMlpImpl::SharedMlpImpl(int64_t in_channels, int64_t out_channels, bool with_activation)
    : conv(register_module("conv", tnn::Conv2d(tnn::Conv2dOptions(in_channels, out_channels, 1).bias(false)))),
      activation(with_activation) {
  bn = register_module("bn", std::make_shared<BnHolder<nn::SyncBatchNorm2d, tnn::BatchNorm2dOptions>>(out_channels))->bn;
  tnn::init::kaiming_normal_(conv->weight);  // pt_utils' default init
}

torch::Tensor SharedMlpImpl::forward(const torch::Tensor& x) {
  torch::Tensor y = bn(nn::Conv(*conv, x));
  return activation ? LeakyRelu(y) : y;
}

AttentivePoolingImpl::AttentivePoolingImpl(int64_t in_channels, int64_t out_channels)
    : fc(register_module("fc", tnn::Conv2d(tnn::Conv2dOptions(in_channels, in_channels, 1).bias(false)))),
      mlp(register_module("mlp", SharedMlp(in_channels, out_channels, true))) {}

torch::Tensor AttentivePoolingImpl::forward(const torch::Tensor& feature_set) {
  const torch::Tensor scores = torch::softmax(nn::Conv(*fc, feature_set), 3);
  return mlp(torch::sum(feature_set * scores, 3, /*keepdim=*/true));
}

BuildingBlockImpl::BuildingBlockImpl(int64_t d_out)
    : mlp1(register_module("mlp1", SharedMlp(10, d_out / 2, true))),
      mlp2(register_module("mlp2", SharedMlp(d_out / 2, d_out / 2, true))),
      att_pooling_1(register_module("att_pooling_1", AttentivePooling(d_out, d_out / 2))),
      att_pooling_2(register_module("att_pooling_2", AttentivePooling(d_out, d_out))) {}

torch::Tensor BuildingBlockImpl::forward(const torch::Tensor& xyz, const torch::Tensor& features,
                                         const torch::Tensor& neighbours) {
  torch::Tensor f_xyz = mlp1(RelativePositionEncoding(xyz, neighbours));
  torch::Tensor f_agg = att_pooling_1(torch::cat({GatherNeighbours(features.squeeze(3), neighbours), f_xyz}, 1));
  f_xyz = mlp2(f_xyz);
  return att_pooling_2(torch::cat({GatherNeighbours(f_agg.squeeze(3), neighbours), f_xyz}, 1));
}

DilatedResBlockImpl::DilatedResBlockImpl(int64_t d_in, int64_t d_out)
    : mlp1(register_module("mlp1", SharedMlp(d_in, d_out / 2, true))),
      mlp2(register_module("mlp2", SharedMlp(d_out, d_out * 2, false))),
      shortcut(register_module("shortcut", SharedMlp(d_in, d_out * 2, false))),
      lfa(register_module("lfa", BuildingBlock(d_out))) {}

torch::Tensor DilatedResBlockImpl::forward(const torch::Tensor& features, const torch::Tensor& xyz,
                                           const torch::Tensor& neighbours) {
  const torch::Tensor f_pc = mlp2(lfa(xyz, mlp1(features), neighbours));
  return torch::leaky_relu(f_pc + shortcut(features), kLeakySlope);
}

struct RandlaNet : tnn::Module {
  // fc0 width, then d_l per level.
  RandlaNet(int fc0_channels, const std::vector<int>& d_out) {
    fc0 = register_module("fc0", Fc0(9, fc0_channels));
    dilated_res_blocks = register_module("dilated_res_blocks", tnn::ModuleList());
    decoder_blocks = register_module("decoder_blocks", tnn::ModuleList());
    const int levels = static_cast<int>(d_out.size());
    int d_in = fc0_channels;
    for (int l = 0; l < levels; ++l) {
      dilated_res_blocks->push_back(DilatedResBlock(d_in, d_out[l]));
      d_in = 2 * d_out[l];
    }
    for (int j = 0; j < levels; ++j) {
      const int skip = j < levels - 1 ? 2 * d_out[levels - 2 - j] : 2 * d_out[0];
      decoder_blocks->push_back(SharedMlp(d_in + skip, skip, true));
      d_in = skip;
    }
  }
  Fc0 fc0{nullptr};
  tnn::ModuleList dilated_res_blocks{nullptr};
  tnn::ModuleList decoder_blocks{nullptr};
};

config::OptionsSchema<RandlaOptions> RandlaSchema() {
  config::OptionsSchema<RandlaOptions> s;
  AddWidthParam(s, &RandlaOptions::width);
  s.Add("levels", &RandlaOptions::levels).Range(1, 8).Help("encoder levels; must equal the pyramid's levels");
  s.Add("neighbours", &RandlaOptions::neighbours)
      .Range(1, 64)
      .Help("k of the per-level kNN; must equal the pyramid's neighbours");
  s.Add("sub_sampling_ratio", &RandlaOptions::sub_sampling_ratio)
      .Range(2, 64)
      .Help("N_{l+1} = N_l / ratio; must equal the pyramid's sub_sampling_ratio");
  AddColorScaleParam(s, &RandlaOptions::color_scale);
  return s;
}

plugin::PluginInfo RandlaInfo() {
  return plugin::MakePluginInfo<RandlaBackbone, RandlaOptions>(
      RandlaBackbone::kKey,
      "RandLA-Net point branch [FFB6D, DFTr]: LocSE + attentive pooling residual blocks over the kNN pyramid, "
      "nearest-neighbour decoder",
      RandlaSchema());
}

RandlaBackbone::RandlaBackbone(const RandlaOptions& options) : options_(options) {}
RandlaBackbone::~RandlaBackbone() = default;

util::Status RandlaBackbone::BindImpl(int /*image_height*/, int /*image_width*/, int num_points) {
  const RandlaOptions& o = options_;
  if (o.levels < 1 || o.neighbours < 1 || o.sub_sampling_ratio < 2) {
    return util::InvalidArgument(std::string(kKey) + ": levels " + std::to_string(o.levels) + ", neighbours " +
                                 std::to_string(o.neighbours) + ", sub_sampling_ratio " +
                                 std::to_string(o.sub_sampling_ratio) + " out of range (>= 1, >= 1, >= 2)");
  }
  if (ScaledChannels(8, o.width) < 1) return util::InvalidArgument(ChannelError(kKey, o.width, "fc0", 8, 1));
  std::vector<int> d_out;
  for (int l = 0; l < o.levels; ++l) {
    const int half = ScaledChannels(16 << l, o.width);
    if (half < 1) {
      return util::InvalidArgument(
          ChannelError(kKey, o.width, "dilated residual block " + std::to_string(l) + "'s mlp1", 16 << l, 1));
    }
    d_out.push_back(2 * half);
  }
  std::vector<int> sizes = {num_points};
  for (int l = 0; l < o.levels; ++l) sizes.push_back(sizes.back() / o.sub_sampling_ratio);
  for (int l = 0; l <= o.levels; ++l) {
    const int needed = l < o.levels ? o.neighbours : 1;
    if (sizes[l] < needed) {
      return util::InvalidArgument(std::string(kKey) + ": " + std::to_string(num_points) + " points with levels " +
                                   std::to_string(o.levels) + " and sub_sampling_ratio " +
                                   std::to_string(o.sub_sampling_ratio) + " leave level " + std::to_string(l) +
                                   " with " + std::to_string(sizes[l]) + " points, fewer than " +
                                   (l < o.levels ? "neighbours " : "") + std::to_string(needed));
    }
  }
  if (!net_) net_ = std::make_shared<RandlaNet>(ScaledChannels(8, o.width), d_out);
  level_points_ = sizes;
  stages_.clear();
  for (int l = 0; l < o.levels; ++l) stages_.push_back({"ds" + std::to_string(l), 0, 0, 0, 2 * d_out[l], sizes[l + 1]});
  for (int j = 0; j < o.levels; ++j) {
    const int channels = j < o.levels - 1 ? 2 * d_out[o.levels - 2 - j] : 2 * d_out[0];
    stages_.push_back({"up" + std::to_string(j), 0, 0, 0, channels, sizes[o.levels - 1 - j]});
  }
  return util::Status::Ok();
}

std::vector<nn::StageShape> RandlaBackbone::Stages() const { return stages_; }

namespace {

// t is batch × rows × cols of `type`; else an error naming the field.
util::Status CheckTensor(const at::Tensor& t, int64_t batch, int64_t rows, int64_t cols, at::ScalarType type,
                         const std::string& field, const std::string& why) {
  if (t.defined() && t.dim() == 3 && t.size(0) == batch && t.size(1) == rows && t.size(2) == cols &&
      t.scalar_type() == type) {
    return util::Status::Ok();
  }
  return util::InvalidArgument(std::string(RandlaBackbone::kKey) + ": input " + field + " is " + nn::TensorText(t) +
                               ", expected " + std::to_string(batch) + "×" + std::to_string(rows) + "×" +
                               std::to_string(cols) + " " + std::string(c10::toString(type)) + why);
}

}  // namespace

util::Status RandlaBackbone::CheckInput(const nn::NetworkInput& input) const {
  const RandlaOptions& o = options_;
  const int64_t n = level_points_.empty() ? 0 : level_points_[0];
  if (!input.cloud.defined() || input.cloud.dim() != 3) {
    return util::InvalidArgument(std::string(kKey) + ": input cloud is " + nn::TensorText(input.cloud) + ", expected B×9×" +
                                 std::to_string(n) + " float");
  }
  const int64_t batch = input.cloud.size(0);
  PV_RETURN_IF_ERROR(CheckTensor(input.cloud, batch, 9, n, at::kFloat, "cloud", " (the point count it was bound to)"));
  const std::size_t levels = static_cast<std::size_t>(o.levels);
  for (const auto& [name, list] : {std::pair<const char*, const std::vector<at::Tensor>*>{"xyz", &input.xyz},
                                   {"neighbours", &input.neighbours},
                                   {"pool", &input.pool},
                                   {"interp", &input.interp}}) {
    if (list->size() != levels) {
      return util::InvalidArgument(std::string(kKey) + ": params levels is " + std::to_string(o.levels) +
                                   " but the input pyramid has " + std::to_string(list->size()) + " levels (" + name +
                                   "); the backbone's levels must equal the preprocess pyramid's levels");
    }
  }
  for (std::size_t l = 0; l < levels; ++l) {
    const std::string at_level = "[" + std::to_string(l) + "]";
    const int64_t rows = level_points_[l], next = level_points_[l + 1];
    if (input.neighbours[l].defined() && input.neighbours[l].dim() == 3 &&
        input.neighbours[l].size(2) != o.neighbours) {
      return util::InvalidArgument(std::string(kKey) + ": params neighbours is " + std::to_string(o.neighbours) +
                                   " but the input pyramid's neighbours" + at_level + " has " +
                                   std::to_string(input.neighbours[l].size(2)) +
                                   "; it must equal the preprocess pyramid's neighbours");
    }
    const std::string why = " (levels " + std::to_string(o.levels) + ", sub_sampling_ratio " +
                            std::to_string(o.sub_sampling_ratio) + ", neighbours " + std::to_string(o.neighbours) + ")";
    PV_RETURN_IF_ERROR(CheckTensor(input.xyz[l], batch, rows, 3, at::kFloat, "xyz" + at_level, why));
    PV_RETURN_IF_ERROR(
        CheckTensor(input.neighbours[l], batch, rows, o.neighbours, at::kLong, "neighbours" + at_level, why));
    PV_RETURN_IF_ERROR(CheckTensor(input.pool[l], batch, next, o.neighbours, at::kLong, "pool" + at_level, why));
    PV_RETURN_IF_ERROR(CheckTensor(input.interp[l], batch, rows, 1, at::kLong, "interp" + at_level, why));
  }
  return util::Status::Ok();
}

util::Result<nn::FeatureExtractor::State> RandlaBackbone::BeginImpl(const nn::NetworkInput& input) {
  PV_CHECK_MSG(net_ != nullptr, kKey << ": Begin before a successful Bind");
  State state;
  state.features = net_->fc0(ScaleCloudColors(input.cloud, 3, options_.color_scale));
  return state;
}

util::Status RandlaBackbone::RunStageImpl(const std::string& stage, const nn::NetworkInput& input, State& state) {
  PV_CHECK_MSG(net_ != nullptr, kKey << ": RunStage before a successful Bind");
  const int levels = options_.levels;
  const bool encoder = stage.starts_with("ds");
  int index = -1;
  if ((encoder || stage.starts_with("up")) && stage.size() > 2) {
    const auto [end, error] = std::from_chars(stage.data() + 2, stage.data() + stage.size(), index);
    if (error != std::errc() || end != stage.data() + stage.size()) index = -1;
  }
  if (index < 0 || index >= levels) {
    return util::InvalidArgument(std::string(kKey) + ": unknown stage '" + stage + "' for " + std::to_string(levels) +
                                 " levels");
  }
  const auto out_of_order = [&] {
    return util::FailedPrecondition(std::string(kKey) + ": stage " + stage + " out of order");
  };
  torch::Tensor& x = state.features;
  if (encoder) {
    // skips = [ds0's full-resolution output, the (fused) outputs of ds0 .. ds{l-1}].
    if (state.skips.size() != static_cast<std::size_t>(index == 0 ? 0 : index)) return out_of_order();
    if (index > 0) state.skips.push_back(x);
    auto& block = *net_->dilated_res_blocks->ptr<DilatedResBlockImpl>(index);
    const torch::Tensor f_encoder = block.forward(x.unsqueeze(3), input.xyz[index], input.neighbours[index]).squeeze(3);
    if (index == 0) state.skips.push_back(f_encoder);
    x = MaxPoolNeighbours(f_encoder, input.pool[index]);
  } else {
    if (state.skips.size() != static_cast<std::size_t>(levels)) return out_of_order();
    const int level = levels - 1 - index;
    const torch::Tensor interpolated = NearestInterpolation(x, input.interp[level]);
    auto& block = *net_->decoder_blocks->ptr<SharedMlpImpl>(index);
    x = block.forward(torch::cat({state.skips[level], interpolated}, 1).unsqueeze(3)).squeeze(3);
  }
  return util::Status::Ok();
}

std::shared_ptr<torch::nn::Module> RandlaBackbone::module() const { return net_; }

}  // namespace posevote::backbones
