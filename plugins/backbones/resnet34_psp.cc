#include "backbones/resnet34_psp.h"

#include <torch/torch.h>

#include <cmath>
#include <sstream>
#include <utility>

#include "backbones/common.h"
#include "backbones/register.h"
#include "posevote/nn/conv.h"
#include "posevote/nn/sync_batch_norm.h"
#include "posevote/util/check.h"

namespace posevote::backbones {

namespace {

namespace tnn = torch::nn;

// extractors.py BasicBlock: conv3×3 (stride) → BN → ReLU → conv3×3 → BN, plus the identity or a
// 1×1 conv + BN downsample when the stride or the width changes, then ReLU. dilation is always 1
// (the reference's _make_layer drops it for BasicBlock, docs/references.md §1.2).
struct BasicBlockImpl : tnn::Module {
  BasicBlockImpl(int64_t in_planes, int64_t planes, int64_t stride)
      : conv1(register_module(
            "conv1", tnn::Conv2d(tnn::Conv2dOptions(in_planes, planes, 3).stride(stride).padding(1).bias(false)))),
        bn1(register_module("bn1", nn::SyncBatchNorm2d(planes))),
        conv2(register_module("conv2", tnn::Conv2d(tnn::Conv2dOptions(planes, planes, 3).padding(1).bias(false)))),
        bn2(register_module("bn2", nn::SyncBatchNorm2d(planes))) {
    if (stride != 1 || in_planes != planes) {
      downsample = register_module(
          "downsample",
          tnn::Sequential(tnn::Conv2d(tnn::Conv2dOptions(in_planes, planes, 1).stride(stride).bias(false)),
                          nn::SyncBatchNorm2d(planes)));
    }
  }
  torch::Tensor forward(const torch::Tensor& x) {
    torch::Tensor out = torch::relu(bn1(conv1(x)));
    out = bn2(conv2(out));
    return torch::relu(out + (downsample ? nn::ForwardSequential(*downsample, x) : x));
  }
  tnn::Conv2d conv1;
  nn::SyncBatchNorm2d bn1;
  tnn::Conv2d conv2;
  nn::SyncBatchNorm2d bn2;
  tnn::Sequential downsample{nullptr};
};
TORCH_MODULE(BasicBlock);

// extractors.py ResNet(BasicBlock, [3, 4, 6, 3]) without avgpool/fc; layer3/4 at stride 1.
struct FeatsImpl : tnn::Module {
  explicit FeatsImpl(const int channels[4])
      : conv1(register_module("conv1",
                              tnn::Conv2d(tnn::Conv2dOptions(3, channels[0], 7).stride(2).padding(3).bias(false)))),
        bn1(register_module("bn1", nn::SyncBatchNorm2d(channels[0]))),
        maxpool(register_module("maxpool", tnn::MaxPool2d(tnn::MaxPool2dOptions(3).stride(2).padding(1)))) {
    constexpr int kBlocks[4] = {3, 4, 6, 3};
    constexpr int kStrides[4] = {1, 2, 1, 1};
    int64_t in_planes = channels[0];
    for (int l = 0; l < 4; ++l) {
      tnn::Sequential layer;
      for (int b = 0; b < kBlocks[l]; ++b) {
        layer->push_back(BasicBlock(in_planes, channels[l], b == 0 ? kStrides[l] : 1));
        in_planes = channels[l];
      }
      layers[l] = register_module("layer" + std::to_string(l + 1), layer);
    }
    // The reference's init: He-normal with n = k·k·out_channels, BN weight 1 and bias 0.
    torch::NoGradGuard no_grad;
    for (const auto& m : modules(/*include_self=*/false)) {
      if (auto* conv = m->as<tnn::Conv2d>()) {
        const auto& k = conv->options.kernel_size();
        const double n = static_cast<double>((*k)[0] * (*k)[1] * conv->options.out_channels());
        conv->weight.normal_(0, std::sqrt(2.0 / n));
      } else if (auto* bn = m->as<tnn::BatchNorm2d>()) {
        bn->weight.fill_(1);
        bn->bias.zero_();
      }
    }
  }
  tnn::Conv2d conv1;
  nn::SyncBatchNorm2d bn1;
  tnn::MaxPool2d maxpool;
  tnn::Sequential layers[4] = {nullptr, nullptr, nullptr, nullptr};
};
TORCH_MODULE(Feats);

// pspnet.py PSPModule: per size an adaptive average pool and a bias-free 1×1 conv, each prior
// upsampled bilinearly to the input size with F.upsample's default (align_corners = false),
// concatenated [priors..., feats], then a 1×1 conv (with bias) and ReLU.
struct PspModuleImpl : tnn::Module {
  PspModuleImpl(int64_t features, int64_t out_features, const std::vector<int>& sizes) {
    stages = register_module("stages", tnn::ModuleList());
    for (int size : sizes) {
      stages->push_back(tnn::Sequential(tnn::AdaptiveAvgPool2d(tnn::AdaptiveAvgPool2dOptions({size, size})),
                                        tnn::Conv2d(tnn::Conv2dOptions(features, features, 1).bias(false))));
    }
    bottleneck = register_module(
        "bottleneck",
        tnn::Conv2d(tnn::Conv2dOptions(features * static_cast<int64_t>(sizes.size() + 1), out_features, 1)));
  }
  torch::Tensor forward(const torch::Tensor& feats) {
    const int64_t h = feats.size(2), w = feats.size(3);
    std::vector<torch::Tensor> priors;
    for (const auto& stage : *stages) {
      priors.push_back(tnn::functional::interpolate(nn::ForwardSequential(*stage->as<tnn::Sequential>(), feats),
                                                    tnn::functional::InterpolateFuncOptions()
                                                        .size(std::vector<int64_t>{h, w})
                                                        .mode(torch::kBilinear)
                                                        .align_corners(false)));
    }
    priors.push_back(feats);
    return torch::relu(nn::Conv(*bottleneck, torch::cat(priors, 1)));
  }
  tnn::ModuleList stages{nullptr};
  tnn::Conv2d bottleneck{nullptr};
};
TORCH_MODULE(PspModule);

// pspnet.py PSPUpsample: bilinear ×2 with align_corners = true, conv3×3 (bias), BN, PReLU.
struct PspUpsampleImpl : tnn::Module {
  PspUpsampleImpl(int64_t in_channels, int64_t out_channels)
      : conv(register_module("conv",
                             tnn::Sequential(tnn::Upsample(tnn::UpsampleOptions()
                                                               .scale_factor(std::vector<double>{2, 2})
                                                               .mode(torch::kBilinear)
                                                               .align_corners(true)),
                                             tnn::Conv2d(tnn::Conv2dOptions(in_channels, out_channels, 3).padding(1)),
                                             nn::SyncBatchNorm2d(out_channels), tnn::PReLU()))) {}
  torch::Tensor forward(const torch::Tensor& x) { return nn::ForwardSequential(*conv, x); }
  tnn::Sequential conv;
};
TORCH_MODULE(PspUpsample);

}  // namespace

// PSPNet(sizes, psp_size = 512, backend = 'resnet34') with the [FFB6D] stage split.
struct ResNet34PspNet : tnn::Module {
  ResNet34PspNet(const int feats_channels[4], int psp_out, int up1_out, int up2_out, int up3_out, int final_out,
                 const ResNet34PspOptions& o)
      : feats(register_module("feats", Feats(feats_channels))),
        psp(register_module("psp", PspModule(feats_channels[3], psp_out, o.psp_sizes))),
        drop_1(register_module("drop_1", tnn::Dropout2d(tnn::Dropout2dOptions(o.psp_dropout)))),
        up_1(register_module("up_1", PspUpsample(psp_out, up1_out))),
        up_2(register_module("up_2", PspUpsample(up1_out, up2_out))),
        up_3(register_module("up_3", PspUpsample(up2_out, up3_out))),
        drop_2(register_module("drop_2", tnn::Dropout2d(tnn::Dropout2dOptions(o.up_dropout)))),
        final_(register_module("final", MakeFinal(up3_out, final_out, o.final == PspFinal::kPvn3d))) {}
  // FFB6D: conv1×1 64→64 + LogSoftmax over channels; PVN3D: conv1×1 64→128 alone (final.0 both).
  static tnn::Sequential MakeFinal(int64_t in, int64_t out, bool pvn3d) {
    tnn::Sequential seq(tnn::Conv2d(tnn::Conv2dOptions(in, out, 1)));
    if (!pvn3d) seq->push_back(tnn::LogSoftmax(tnn::LogSoftmaxOptions(1)));
    return seq;
  }
  Feats feats;
  PspModule psp;
  tnn::Dropout2d drop_1;
  PspUpsample up_1, up_2, up_3;
  tnn::Dropout2d drop_2;
  tnn::Sequential final_;
};

config::OptionsSchema<ResNet34PspOptions> ResNet34PspSchema() {
  config::OptionsSchema<ResNet34PspOptions> s;
  AddWidthParam(s, &ResNet34PspOptions::width);
  s.Add("psp_sizes", &ResNet34PspOptions::psp_sizes).Range(1, 64).Help("PSP pyramid pooling output sizes");
  s.Add("psp_dropout", &ResNet34PspOptions::psp_dropout).Range(0, 1).Help("Dropout2d after the PSP module (training)");
  s.Add("up_dropout", &ResNet34PspOptions::up_dropout).Range(0, 1).Help("Dropout2d after up0 and up1 (training)");
  s.Add("final", &ResNet34PspOptions::final)
      .Choices({{"ffb6d", PspFinal::kFfb6d}, {"pvn3d", PspFinal::kPvn3d}})
      .Help(
          "the branch's end: ffb6d = conv1x1 64->64 + LogSoftmax at up2 and up3 (FFB6D, DFTr); pvn3d = "
          "up2 unchanged, conv1x1 64->128 without LogSoftmax at up3 (PVN3D's Modified_PSPNet)");
  return s;
}

plugin::PluginInfo ResNet34PspInfo() {
  return plugin::MakePluginInfo<ResNet34PspBackbone, ResNet34PspOptions>(
      ResNet34PspBackbone::kKey,
      "ResNet34-PSPNet image branch [FFB6D, DFTr, PVN3D]: stride-8 ResNet34, PSP, three PSPUpsample, shared "
      "LogSoftmax final (or PVN3D's 64->128 final)",
      ResNet34PspSchema());
}

ResNet34PspBackbone::ResNet34PspBackbone(const ResNet34PspOptions& options) : options_(options) {}
ResNet34PspBackbone::~ResNet34PspBackbone() = default;

util::Status ResNet34PspBackbone::BindImpl(int image_height, int image_width, int /*num_points*/) {
  const double w = options_.width;
  struct Layer {
    const char* name;
    int base;
    int minimum;
  };
  constexpr Layer kLayers[] = {{"layer1", 64, 1},
                               {"layer2", 128, 1},
                               {"layer3", 256, 1},
                               {"layer4", 512, 1},
                               {"the PSP bottleneck", 1024, 1},
                               {"up_1", 256, 1},
                               {"up_2 and up_3", 64, 2} /* final: a 1-channel LogSoftmax is identically 0 */};
  const bool pvn3d = options_.final == PspFinal::kPvn3d;
  for (const Layer& layer : kLayers) {
    const int minimum = pvn3d && layer.minimum == 2 ? 1 : layer.minimum;  // no LogSoftmax in PVN3D's final
    if (ScaledChannels(layer.base, w) < minimum) {
      return util::InvalidArgument(ChannelError(kKey, w, layer.name, layer.base, minimum));
    }
  }
  if (options_.psp_sizes.empty()) return util::InvalidArgument(std::string(kKey) + ": psp_sizes is empty");
  for (const auto& [name, value] : {std::pair<const char*, int>{"height", image_height}, {"width", image_width}}) {
    if (value <= 0 || value % 8 != 0) {
      return util::InvalidArgument(std::string(kKey) + ": image " + name + " " + std::to_string(value) +
                                   " is not a positive multiple of 8 (ds1-ds3 run at stride 8 and up3 must give "
                                   "the input size back)");
    }
  }
  if (!net_) {
    const int feats[4] = {ScaledChannels(64, w), ScaledChannels(128, w), ScaledChannels(256, w),
                          ScaledChannels(512, w)};
    net_ = std::make_shared<ResNet34PspNet>(feats, ScaledChannels(1024, w), ScaledChannels(256, w),
                                            ScaledChannels(64, w), ScaledChannels(64, w),
                                            pvn3d ? ScaledChannels(128, w) : ScaledChannels(64, w), options_);
  }
  height_ = image_height;
  width_ = image_width;
  const int h = image_height, wd = image_width;
  const int c64 = ScaledChannels(64, w);
  stages_ = {
      {"ds0", c64, h / 4, wd / 4, 0, 0},
      {"ds1", ScaledChannels(128, w), h / 8, wd / 8, 0, 0},
      {"ds2", ScaledChannels(512, w), h / 8, wd / 8, 0, 0},
      {"ds3", ScaledChannels(1024, w), h / 8, wd / 8, 0, 0},
      {"up0", ScaledChannels(256, w), h / 4, wd / 4, 0, 0},
      {"up1", c64, h / 2, wd / 2, 0, 0},
      {"up2", c64, h / 2, wd / 2, 0, 0},
      {"up3", pvn3d ? ScaledChannels(128, w) : c64, h, wd, 0, 0},
  };
  return util::Status::Ok();
}

std::vector<nn::StageShape> ResNet34PspBackbone::Stages() const { return stages_; }

util::Status ResNet34PspBackbone::CheckInput(const nn::NetworkInput& input) const {
  const at::Tensor& rgb = input.rgb;
  if (!rgb.defined() || rgb.dim() != 4 || rgb.size(1) != 3 || rgb.size(2) != height_ || rgb.size(3) != width_ ||
      rgb.scalar_type() != at::kFloat) {
    std::ostringstream got;
    if (rgb.defined()) {
      got << rgb.sizes() << " " << rgb.scalar_type();
    } else {
      got << "undefined";
    }
    return util::InvalidArgument(std::string(kKey) + ": input rgb is " + got.str() + ", expected B×3×" +
                                 std::to_string(height_) + "×" + std::to_string(width_) +
                                 " float (the size it was bound to)");
  }
  return util::Status::Ok();
}

util::Result<nn::FeatureExtractor::State> ResNet34PspBackbone::BeginImpl(const nn::NetworkInput& input) {
  PV_CHECK_MSG(net_ != nullptr, kKey << ": Begin before a successful Bind");
  State state;
  FeatsImpl& feats = *net_->feats;
  state.features = feats.maxpool(torch::relu(feats.bn1(feats.conv1(input.rgb))));
  return state;
}

util::Status ResNet34PspBackbone::RunStageImpl(const std::string& stage, const nn::NetworkInput& /*input*/,
                                               State& state) {
  PV_CHECK_MSG(net_ != nullptr, kKey << ": RunStage before a successful Bind");
  ResNet34PspNet& net = *net_;
  torch::Tensor& x = state.features;
  if (stage == "ds0") {
    x = net.feats->layers[0]->forward(x);
  } else if (stage == "ds1") {
    x = net.feats->layers[1]->forward(x);
  } else if (stage == "ds2") {
    x = net.feats->layers[3]->forward(net.feats->layers[2]->forward(x));
  } else if (stage == "ds3") {
    x = net.drop_1(net.psp(x));
  } else if (stage == "up0") {
    x = net.drop_2(net.up_1(x));
  } else if (stage == "up1") {
    x = net.drop_2(net.up_2(x));
  } else if (stage == "up2") {
    if (options_.final != PspFinal::kPvn3d) x = nn::ForwardSequential(*net.final_, x);
  } else if (stage == "up3") {
    x = nn::ForwardSequential(*net.final_, net.up_3(x));
  } else {
    return util::InvalidArgument(std::string(kKey) + ": unknown stage '" + stage + "' (ds0..ds3, up0..up3)");
  }
  return util::Status::Ok();
}

std::shared_ptr<torch::nn::Module> ResNet34PspBackbone::module() const { return net_; }

}  // namespace posevote::backbones
