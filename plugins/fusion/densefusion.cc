#include "posevote/nn/conv.h"
#include "fusion/densefusion.h"

#include <cmath>
#include <string>

#include "fusion/dftr.h"
#include "fusion/register.h"

namespace posevote::fusion {

namespace tnn = torch::nn;

namespace {

// Shared by both final fusions: the bound shape checks of Bind.
util::Status CheckFinalShape(const std::string& key, const nn::StageShape& input) {
  if (input.image_channels < 1 || input.image_height < 1 || input.image_width < 1) {
    return util::FailedPrecondition(key + " at stage '" + input.stage + "': needs image features, got " +
                                    std::to_string(input.image_channels) + " channels at " +
                                    std::to_string(input.image_height) + "×" + std::to_string(input.image_width));
  }
  if (input.point_channels < 1 || input.num_points < 1) {
    return util::FailedPrecondition(key + " at stage '" + input.stage + "': needs point features, got " +
                                    std::to_string(input.point_channels) + " channels for " +
                                    std::to_string(input.num_points) + " points");
  }
  return util::Status::Ok();
}

// Gathers the image features at `choose` after checking both inputs against the bound shape.
util::Result<at::Tensor> GatherChecked(const std::string& key, const nn::StageShape& bound, const at::Tensor& image,
                         const at::Tensor& points, const nn::NetworkInput& input) {
  const std::string label = key + " at stage '" + bound.stage + "'";
  if (!image.defined() || image.dim() != 4 || image.size(1) != bound.image_channels ||
      image.size(2) != bound.image_height || image.size(3) != bound.image_width) {
    return util::InvalidArgument(label + ": image features: expected B×" + std::to_string(bound.image_channels) +
                                 "×" + std::to_string(bound.image_height) + "×" + std::to_string(bound.image_width) +
                                 ", got " + ShapeText(image));
  }
  if (!points.defined() || points.dim() != 3 || points.size(0) != image.size(0) ||
      points.size(1) != bound.point_channels || points.size(2) != bound.num_points) {
    return util::InvalidArgument(label + ": point features: expected " + std::to_string(image.size(0)) + "×" +
                                 std::to_string(bound.point_channels) + "×" + std::to_string(bound.num_points) +
                                 ", got " + ShapeText(points));
  }
  util::Result<at::Tensor> rgb = GatherPixels(image, input.choose);
  if (!rgb.ok()) return util::Status(rgb.status().code(), label + ": " + rgb.status().message());
  if (rgb->size(2) != points.size(2)) {
    return util::InvalidArgument(label + ": choose has " + std::to_string(rgb->size(2)) +
                                 " points, the point features " + std::to_string(points.size(2)));
  }
  return rgb;
}

std::int64_t ScaledWidth(double base, double width) { return static_cast<std::int64_t>(std::lround(base * width)); }

}  // namespace

util::Result<at::Tensor> GatherPixels(const at::Tensor& image, const at::Tensor& choose) {
  if (!image.defined() || image.dim() != 4) {
    return util::InvalidArgument("GatherPixels: image features must be B×C×H×W, got " + ShapeText(image));
  }
  const std::int64_t batch = image.size(0), channels = image.size(1);
  const std::int64_t pixels = image.size(2) * image.size(3);
  if (!choose.defined() || choose.scalar_type() != at::kLong ||
      !(choose.dim() == 2 || (choose.dim() == 3 && choose.size(1) == 1)) || choose.size(0) != batch) {
    return util::InvalidArgument("GatherPixels: choose must be int64 " + std::to_string(batch) + "×N, got " +
                                 ShapeText(choose));
  }
  const at::Tensor index = choose.reshape({batch, 1, -1});
  if (index.numel() > 0) {
    const std::int64_t lo = index.min().item<std::int64_t>(), hi = index.max().item<std::int64_t>();
    if (lo < 0 || hi >= pixels) {
      return util::InvalidArgument("GatherPixels: choose holds pixel indices in [" + std::to_string(lo) + ", " +
                                   std::to_string(hi) + "], expected [0, " + std::to_string(pixels) + ") for " +
                                   std::to_string(image.size(2)) + "×" + std::to_string(image.size(3)) + " features");
    }
  }
  return at::gather(image.reshape({batch, channels, pixels}), 2, index.expand({batch, channels, index.size(2)}));
}

DenseFusionWidths DenseFusionWidthsFor(double width) {
  return {ScaledWidth(256, width), ScaledWidth(512, width), ScaledWidth(1024, width)};
}

DenseFusionImpl::DenseFusionImpl(std::int64_t rgb_channels, std::int64_t point_channels,
                                 const DenseFusionWidths& widths)
    : out_channels_(rgb_channels + point_channels + 2 * widths.local + widths.global),
      conv2_rgb_(register_module("conv2_rgb", tnn::Conv1d(rgb_channels, widths.local, 1))),
      conv2_cld_(register_module("conv2_cld", tnn::Conv1d(point_channels, widths.local, 1))),
      conv3_(register_module("conv3", tnn::Conv1d(rgb_channels + point_channels, widths.hidden, 1))),
      conv4_(register_module("conv4", tnn::Conv1d(widths.hidden, widths.global, 1))) {}

at::Tensor DenseFusionImpl::forward(const at::Tensor& rgb, const at::Tensor& points) {
  const at::Tensor feat_1 = at::cat({rgb, points}, 1);
  const at::Tensor feat_2 = at::cat({torch::relu(nn::Conv(*conv2_rgb_, rgb)), torch::relu(nn::Conv(*conv2_cld_, points))}, 1);
  const at::Tensor hidden = torch::relu(nn::Conv(*conv4_, torch::relu(nn::Conv(*conv3_, feat_1))));
  const at::Tensor global = hidden.mean(2, /*keepdim=*/true).expand({-1, -1, points.size(2)});
  return at::cat({feat_1, feat_2, global}, 1);
}

config::OptionsSchema<DenseFusionOptions> DenseFusionSchema() {
  config::OptionsSchema<DenseFusionOptions> schema;
  schema.Add("width", &DenseFusionOptions::width)
      .Range(1e-3, 64.0)
      .Help("multiplier of the 256/512/1024 conv widths (1 = DFTr's 1664 channels for 64+64 inputs)");
  return schema;
}

DenseFusionFinal::DenseFusionFinal(const DenseFusionOptions& options) : options_(options) {}

util::Result<nn::StageShape> DenseFusionFinal::BindImpl(const nn::StageShape& input) {
  PV_RETURN_IF_ERROR(CheckFinalShape("fusion/densefusion", input));
  const DenseFusionWidths widths = DenseFusionWidthsFor(options_.width);
  if (widths.local < 1 || widths.hidden < 1 || widths.global < 1) {
    return util::InvalidArgument("fusion/densefusion: width " + std::to_string(options_.width) +
                                 " makes a conv with 0 channels (256·width must be >= 0.5)");
  }
  fusion_ = DenseFusion(input.image_channels, input.point_channels, widths);
  bound_ = input;
  nn::StageShape out;
  out.stage = input.stage;
  out.point_channels = static_cast<int>(fusion_->out_channels());
  out.num_points = input.num_points;
  return out;
}

util::Result<std::pair<at::Tensor, at::Tensor>> DenseFusionFinal::FuseImpl(const at::Tensor& image_features,
                                                                           const at::Tensor& point_features,
                                                                           const nn::NetworkInput& input) {
  PV_CHECK_MSG(!fusion_.is_empty(), "fusion/densefusion: Fuse before Bind");
  const util::Result<at::Tensor> rgb =
      GatherChecked("fusion/densefusion", bound_, image_features, point_features, input);
  if (!rgb.ok()) return rgb.status();
  return std::pair{at::Tensor(), fusion_->forward(*rgb, point_features)};
}

std::shared_ptr<torch::nn::Module> DenseFusionFinal::module() const { return fusion_.ptr(); }

config::OptionsSchema<ConcatOptions> ConcatSchema() { return {}; }

ConcatFinal::ConcatFinal(const ConcatOptions& /*options*/) : module_(std::make_shared<torch::nn::Module>("Concat")) {}

util::Result<nn::StageShape> ConcatFinal::BindImpl(const nn::StageShape& input) {
  PV_RETURN_IF_ERROR(CheckFinalShape("fusion/concat", input));
  bound_ = input;
  nn::StageShape out;
  out.stage = input.stage;
  out.point_channels = input.image_channels + input.point_channels;
  out.num_points = input.num_points;
  return out;
}

util::Result<std::pair<at::Tensor, at::Tensor>> ConcatFinal::FuseImpl(const at::Tensor& image_features,
                                                                      const at::Tensor& point_features,
                                                                      const nn::NetworkInput& input) {
  PV_CHECK_MSG(bound_.image_channels > 0, "fusion/concat: Fuse before Bind");
  const util::Result<at::Tensor> rgb = GatherChecked("fusion/concat", bound_, image_features, point_features, input);
  if (!rgb.ok()) return rgb.status();
  return std::pair{at::Tensor(), at::cat({*rgb, point_features}, 1)};
}

std::shared_ptr<torch::nn::Module> ConcatFinal::module() const { return module_; }

plugin::PluginInfo DenseFusionPluginInfo() {
  return plugin::MakePluginInfo<DenseFusionFinal, DenseFusionOptions>(
      "fusion/densefusion",
      "final fusion: gathered pixel features, per-point convs and an average-pooled global feature, "
      "1664 channels for 64+64 [DFTr, PVN3D]",
      DenseFusionSchema());
}

plugin::PluginInfo ConcatPluginInfo() {
  return plugin::MakePluginInfo<ConcatFinal, ConcatOptions>(
      "fusion/concat", "final fusion: gathered pixel features concatenated with the point features [FFB6D]",
      ConcatSchema());
}

}  // namespace posevote::fusion
