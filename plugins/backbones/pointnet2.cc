#include "backbones/pointnet2.h"

#include <cmath>
#include <sstream>
#include <utility>

#include "backbones/cloud_colors.h"
#include "backbones/common.h"
#include "backbones/pointnet2_grouping.h"
#include "backbones/randla.h"  // GatherNeighbours
#include "backbones/register.h"
#include "posevote/nn/conv.h"
#include "posevote/nn/sync_batch_norm.h"
#include "posevote/util/check.h"

namespace posevote::backbones {

namespace tnn = torch::nn;

namespace {

constexpr int kLevels = 4;
constexpr int kScales = 2;
constexpr int kInputFeatures = 6;  // cloud rows 3–8: rgb, normal

// The reference MLP widths (width 1), docs/references.md §3.8 / Pointnet2MSG.
const int kSaWidths[kLevels][kScales][3] = {{{16, 16, 32}, {32, 32, 64}},
                                            {{64, 64, 128}, {64, 96, 128}},
                                            {{128, 196, 256}, {128, 196, 256}},
                                            {{256, 256, 512}, {256, 384, 512}}};
// FP_modules[i] propagates to level i.
const int kFpWidths[kLevels][2] = {{128, 128}, {256, 256}, {512, 512}, {512, 512}};

}  // namespace

// The module types of PointNet2Net (named, not anonymous: PointNet2Net has external linkage).
namespace pn2 {

// One pt_utils.Conv2d(bn=True): conv (no bias) + BatchNorm2d + ReLU; He-normal conv weights.
struct Pn2ConvBnReluImpl : tnn::Module {
  Pn2ConvBnReluImpl(int64_t in_channels, int64_t out_channels)
      : conv(register_module("conv", tnn::Conv2d(tnn::Conv2dOptions(in_channels, out_channels, 1).bias(false)))),
        bn(register_module("bn", nn::SyncBatchNorm2d(out_channels))) {
    torch::NoGradGuard no_grad;
    tnn::init::kaiming_normal_(conv->weight);
  }
  torch::Tensor forward(const torch::Tensor& x) { return torch::relu(bn(nn::Conv(*conv, x))); }
  tnn::Conv2d conv;
  nn::SyncBatchNorm2d bn;
};
TORCH_MODULE(Pn2ConvBnRelu);

// pt_utils.SharedMLP: layer0, layer1, ... on B×C×rows×cols.
struct Pn2SharedMlpImpl : tnn::Module {
  explicit Pn2SharedMlpImpl(const std::vector<int64_t>& channels) {
    for (std::size_t i = 0; i + 1 < channels.size(); ++i) {
      layers.push_back(register_module("layer" + std::to_string(i), Pn2ConvBnRelu(channels[i], channels[i + 1])));
    }
  }
  torch::Tensor forward(torch::Tensor x) {
    for (auto& layer : layers) x = layer->forward(x);
    return x;
  }
  std::vector<Pn2ConvBnRelu> layers;
};
TORCH_MODULE(Pn2SharedMlp);

// PointnetSAModuleMSG: mlps.<s>.
struct SetAbstractionImpl : tnn::Module {
  SetAbstractionImpl() : mlps(register_module("mlps", tnn::ModuleList())) {}
  tnn::ModuleList mlps;
};
TORCH_MODULE(SetAbstraction);

// PointnetFPModule: mlp.
struct FeaturePropagationImpl : tnn::Module {
  explicit FeaturePropagationImpl(const std::vector<int64_t>& channels)
      : mlp(register_module("mlp", Pn2SharedMlp(channels))) {}
  Pn2SharedMlp mlp;
};
TORCH_MODULE(FeaturePropagation);

}  // namespace pn2

namespace {

// Positions in State::skips: the per-batch geometry, then the feature skips of levels 0..3.
constexpr std::size_t XyzSlot(int level) { return static_cast<std::size_t>(level); }  // 0..4
constexpr std::size_t GroupSlot(int level, int scale) { return 5 + static_cast<std::size_t>(level * kScales + scale); }
constexpr std::size_t InterpIndexSlot(int level) { return 5 + kLevels * kScales + 2 * static_cast<std::size_t>(level); }
constexpr std::size_t InterpWeightSlot(int level) { return InterpIndexSlot(level) + 1; }
constexpr std::size_t kGeometrySlots = 5 + kLevels * kScales + 2 * kLevels;
constexpr std::size_t FeatureSlot(int level) { return kGeometrySlots + static_cast<std::size_t>(level); }

}  // namespace

using pn2::FeaturePropagation;
using pn2::FeaturePropagationImpl;
using pn2::Pn2SharedMlp;
using pn2::Pn2SharedMlpImpl;
using pn2::SetAbstraction;
using pn2::SetAbstractionImpl;

struct PointNet2Net : tnn::Module {
  PointNet2Net(const std::vector<std::vector<std::vector<int64_t>>>& sa, const std::vector<std::vector<int64_t>>& fp)
      : SA_modules(register_module("SA_modules", tnn::ModuleList())),
        FP_modules(register_module("FP_modules", tnn::ModuleList())) {
    for (const auto& level : sa) {
      SetAbstraction module;
      for (const auto& scale : level) module->mlps->push_back(Pn2SharedMlp(scale));
      SA_modules->push_back(module);
    }
    for (const auto& channels : fp) FP_modules->push_back(FeaturePropagation(channels));
  }
  Pn2SharedMlpImpl& sa_mlp(int level, int scale) {
    return *SA_modules->ptr<SetAbstractionImpl>(level)->mlps->ptr<Pn2SharedMlpImpl>(scale);
  }
  Pn2SharedMlpImpl& fp_mlp(int level) { return *FP_modules->ptr<FeaturePropagationImpl>(level)->mlp; }
  tnn::ModuleList SA_modules;
  tnn::ModuleList FP_modules;
};

config::OptionsSchema<PointNet2Options> PointNet2Schema() {
  config::OptionsSchema<PointNet2Options> s;
  AddWidthParam(s, &PointNet2Options::width);
  s.Add("npoints", &PointNet2Options::npoints)
      .Min(3)
      .Help("centres of the 4 set abstraction levels, decreasing (PVN3D: 2048, 1024, 512, 128 of 12288 points)");
  s.Add("radii", &PointNet2Options::radii)
      .Unit("m")
      .Min(1e-6)
      .Help("ball query radii, 2 per level, level-major (PVN3D: 0.0175 0.025, 0.025 0.05, 0.05 0.1, 0.1 0.2)");
  s.Add("nsamples", &PointNet2Options::nsamples).Min(1).Help("neighbours per scale, 2 values (PVN3D: 16, 32)");
  AddColorScaleParam(s, &PointNet2Options::color_scale);
  return s;
}

plugin::PluginInfo PointNet2Info() {
  return plugin::MakePluginInfo<PointNet2Backbone, PointNet2Options>(
      PointNet2Backbone::kKey,
      "PointNet++ MSG point branch [PVN3D]: furthest point sampling and ball query on the CPU, 4 multi-scale set "
      "abstraction levels, 3-NN feature propagation back to every point",
      PointNet2Schema());
}

PointNet2Backbone::PointNet2Backbone(const PointNet2Options& options) : options_(options) {}
PointNet2Backbone::~PointNet2Backbone() = default;

util::Status PointNet2Backbone::BindImpl(int /*image_height*/, int /*image_width*/, int num_points) {
  const PointNet2Options& o = options_;
  const std::string key = kKey;
  if (o.npoints.size() != kLevels) {
    return util::InvalidArgument(key + ": npoints needs " + std::to_string(kLevels) + " values (one per level), got " +
                                 std::to_string(o.npoints.size()));
  }
  int previous = num_points;
  for (int l = 0; l < kLevels; ++l) {
    if (o.npoints[l] > previous || o.npoints[l] < 3) {
      return util::InvalidArgument(key + ": npoints[" + std::to_string(l) + "] is " + std::to_string(o.npoints[l]) +
                                   ", expected 3 to " + std::to_string(previous) + " (at most the " +
                                   (l == 0 ? "num_points" : "previous level's centres") + ")");
    }
    previous = o.npoints[l];
  }
  if (o.radii.size() != kLevels * kScales) {
    return util::InvalidArgument(key + ": radii needs " + std::to_string(kLevels * kScales) +
                                 " values (2 per level), got " + std::to_string(o.radii.size()));
  }
  for (std::size_t i = 0; i < o.radii.size(); ++i) {
    if (!(o.radii[i] > 0.0) || !std::isfinite(o.radii[i])) {
      return util::InvalidArgument(key + ": radii[" + std::to_string(i) + "] must be positive");
    }
  }
  if (o.nsamples.size() != kScales || o.nsamples[0] < 1 || o.nsamples[1] < 1) {
    return util::InvalidArgument(key + ": nsamples needs 2 positive values (one per scale)");
  }
  // Channel tables.
  std::vector<std::vector<std::vector<int64_t>>> sa(kLevels);
  std::vector<int> level_channels = {kInputFeatures};
  for (int l = 0; l < kLevels; ++l) {
    int out = 0;
    for (int s = 0; s < kScales; ++s) {
      std::vector<int64_t> channels = {level_channels.back() + 3};
      for (int k = 0; k < 3; ++k) {
        const int c = ScaledChannels(kSaWidths[l][s][k], o.width);
        if (c < 1) {
          return util::InvalidArgument(ChannelError(key, o.width,
                                                    "SA_modules." + std::to_string(l) + ".mlps." + std::to_string(s) +
                                                        ".layer" + std::to_string(k),
                                                    kSaWidths[l][s][k], 1));
        }
        channels.push_back(c);
      }
      out += static_cast<int>(channels.back());
      sa[l].push_back(std::move(channels));
    }
    level_channels.push_back(out);
  }
  std::vector<std::vector<int64_t>> fp(kLevels);
  std::vector<int> fp_out(kLevels);
  for (int l = kLevels - 1; l >= 0; --l) {
    const int from = l == kLevels - 1 ? level_channels[kLevels] : fp_out[l + 1];
    std::vector<int64_t> channels = {from + level_channels[l]};
    for (int k = 0; k < 2; ++k) {
      const int c = ScaledChannels(kFpWidths[l][k], o.width);
      if (c < 1) {
        return util::InvalidArgument(
            ChannelError(key, o.width, "FP_modules." + std::to_string(l) + ".mlp.layer" + std::to_string(k),
                         kFpWidths[l][k], 1));
      }
      channels.push_back(c);
    }
    fp_out[l] = static_cast<int>(channels.back());
    fp[l] = std::move(channels);
  }
  if (!net_) net_ = std::make_shared<PointNet2Net>(sa, fp);
  level_points_ = {num_points};
  for (int l = 0; l < kLevels; ++l) level_points_.push_back(o.npoints[l]);
  stages_.clear();
  for (int l = 0; l < kLevels; ++l) {
    stages_.push_back({"ds" + std::to_string(l), 0, 0, 0, level_channels[l + 1], level_points_[l + 1]});
  }
  for (int j = 0; j < kLevels; ++j) {
    const int l = kLevels - 1 - j;
    stages_.push_back({"up" + std::to_string(j), 0, 0, 0, fp_out[l], level_points_[l]});
  }
  return util::Status::Ok();
}

std::vector<nn::StageShape> PointNet2Backbone::Stages() const { return stages_; }

util::Status PointNet2Backbone::CheckInput(const nn::NetworkInput& input) const {
  const int64_t n = level_points_.empty() ? 0 : level_points_[0];
  const at::Tensor& cloud = input.cloud;
  if (!cloud.defined() || cloud.dim() != 3 || cloud.size(1) != 9 || cloud.size(2) != n ||
      cloud.scalar_type() != at::kFloat) {
    return util::InvalidArgument(std::string(kKey) + ": input cloud is " + nn::TensorText(cloud) + ", expected B×9×" +
                                 std::to_string(n) + " float (the point count it was bound to)");
  }
  return util::Status::Ok();
}

util::Result<nn::FeatureExtractor::State> PointNet2Backbone::BeginImpl(const nn::NetworkInput& input) {
  PV_CHECK_MSG(net_ != nullptr, kKey << ": Begin before a successful Bind");
  const at::Tensor xyz_all = input.cloud.narrow(1, 0, 3).transpose(1, 2).to(torch::kCPU).contiguous();  // B×N×3
  if (!torch::isfinite(xyz_all).all().item<bool>()) {
    return util::InvalidArgument(std::string(kKey) + ": input cloud has non-finite coordinates");
  }
  const int64_t batch = xyz_all.size(0);
  const auto device = input.cloud.device();
  const auto floats = torch::TensorOptions().dtype(torch::kFloat);
  const auto longs = torch::TensorOptions().dtype(torch::kLong);
  State state;
  state.skips.resize(kGeometrySlots);
  for (int l = 0; l <= kLevels; ++l) state.skips[XyzSlot(l)] = torch::empty({batch, level_points_[l], 3}, floats);
  for (int l = 0; l < kLevels; ++l) {
    for (int s = 0; s < kScales; ++s) {
      state.skips[GroupSlot(l, s)] = torch::empty({batch, level_points_[l + 1], options_.nsamples[s]}, longs);
    }
    state.skips[InterpIndexSlot(l)] = torch::empty({batch, level_points_[l], 3}, longs);
    state.skips[InterpWeightSlot(l)] = torch::empty({batch, level_points_[l], 3}, floats);
  }
  for (int64_t b = 0; b < batch; ++b) {
    std::vector<Points3f> levels(kLevels + 1);
    levels[0] = Eigen::Map<const Points3f>(xyz_all[b].data_ptr<float>(), level_points_[0], 3);
    for (int l = 0; l < kLevels; ++l) {
      const std::vector<int> picked = PointNet2Fps(levels[l], level_points_[l + 1]);
      levels[l + 1].resize(level_points_[l + 1], 3);
      for (std::size_t i = 0; i < picked.size(); ++i) levels[l + 1].row(static_cast<Eigen::Index>(i)) = levels[l].row(picked[i]);
      for (int s = 0; s < kScales; ++s) {
        const auto group = BallQuery(levels[l], levels[l + 1], static_cast<float>(options_.radii[l * kScales + s]),
                                     options_.nsamples[s]);
        int64_t* out = state.skips[GroupSlot(l, s)][b].data_ptr<int64_t>();
        for (Eigen::Index i = 0; i < group.size(); ++i) out[i] = group.data()[i];
      }
    }
    for (int l = 0; l <= kLevels; ++l) {
      std::copy(levels[l].data(), levels[l].data() + levels[l].size(), state.skips[XyzSlot(l)][b].data_ptr<float>());
    }
    for (int l = 0; l < kLevels; ++l) {
      const ThreeNearestResult nearest = ThreeNearest(levels[l + 1], levels[l]);
      int64_t* index = state.skips[InterpIndexSlot(l)][b].data_ptr<int64_t>();
      for (Eigen::Index i = 0; i < nearest.index.size(); ++i) index[i] = nearest.index.data()[i];
      std::copy(nearest.weight.data(), nearest.weight.data() + nearest.weight.size(),
                state.skips[InterpWeightSlot(l)][b].data_ptr<float>());
    }
  }
  if (device != torch::Device(torch::kCPU)) {
    for (at::Tensor& t : state.skips) t = t.to(device);
  }
  state.features = ScaleCloudColors(input.cloud.narrow(1, 3, kInputFeatures), 0, options_.color_scale);  // B×6×N
  return state;
}

util::Status PointNet2Backbone::RunStageImpl(const std::string& stage, const nn::NetworkInput& /*input*/,
                                             State& state) {
  PV_CHECK_MSG(net_ != nullptr, kKey << ": RunStage before a successful Bind");
  const bool encoder = stage.starts_with("ds");
  const int index = stage.size() == 3 ? stage[2] - '0' : -1;
  if (!(encoder || stage.starts_with("up")) || index < 0 || index >= kLevels) {
    return util::InvalidArgument(std::string(kKey) + ": unknown stage '" + stage + "' (ds0..ds3, up0..up3)");
  }
  const auto out_of_order = [&] {
    return util::FailedPrecondition(std::string(kKey) + ": stage " + stage + " out of order");
  };
  torch::Tensor& x = state.features;
  if (encoder) {
    const int l = index;
    if (state.skips.size() != FeatureSlot(l)) return out_of_order();
    state.skips.push_back(x);  // the (fused) input of level l: the skip of FP_modules[l]
    const torch::Tensor xyz = state.skips[XyzSlot(l)].transpose(1, 2);            // B×3×n_l
    const torch::Tensor centres = state.skips[XyzSlot(l + 1)].transpose(1, 2);    // B×3×npoint
    std::vector<torch::Tensor> scales;
    for (int s = 0; s < kScales; ++s) {
      const torch::Tensor& group = state.skips[GroupSlot(l, s)];
      const torch::Tensor grouped_xyz = GatherNeighbours(xyz, group) - centres.unsqueeze(3);
      const torch::Tensor grouped = torch::cat({grouped_xyz, GatherNeighbours(x, group)}, 1);
      scales.push_back(std::get<0>(net_->sa_mlp(l, s).forward(grouped).max(3)));
    }
    x = torch::cat(scales, 1);
  } else {
    const int l = kLevels - 1 - index;
    if (state.skips.size() != FeatureSlot(kLevels)) return out_of_order();
    const torch::Tensor& weight = state.skips[InterpWeightSlot(l)];  // B×n_l×3
    const torch::Tensor interpolated =
        (GatherNeighbours(x, state.skips[InterpIndexSlot(l)]) * weight.unsqueeze(1)).sum(3);  // B×C×n_l
    x = net_->fp_mlp(l).forward(torch::cat({interpolated, state.skips[FeatureSlot(l)]}, 1).unsqueeze(3)).squeeze(3);
  }
  return util::Status::Ok();
}

std::shared_ptr<torch::nn::Module> PointNet2Backbone::module() const { return net_; }

}  // namespace posevote::backbones
