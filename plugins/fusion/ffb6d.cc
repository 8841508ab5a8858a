#include "fusion/ffb6d.h"

#include <vector>

#include "fusion/register.h"

namespace posevote::fusion {

namespace {

// "ds2" → (true, 2), "up0" → (false, 0); false for anything else.
bool ParseStage(const std::string& stage, bool& encoder, int& index) {
  if (stage.size() < 3 || (!stage.starts_with("ds") && !stage.starts_with("up"))) return false;
  int value = 0;
  for (std::size_t i = 2; i < stage.size(); ++i) {
    if (stage[i] < '0' || stage[i] > '9' || value > 1000) return false;
    value = value * 10 + (stage[i] - '0');
  }
  encoder = stage.starts_with("ds");
  index = value;
  return true;
}

}  // namespace

Ffb6dFusionModuleImpl::Ffb6dFusionModuleImpl(std::int64_t image_channels, std::int64_t point_channels)
    : r2p_pre_(register_module("r2p_pre", ConvBnRelu(image_channels, point_channels))),
      r2p_fuse_(register_module("r2p_fuse", ConvBnRelu(2 * point_channels, point_channels))),
      p2r_pre_(register_module("p2r_pre", ConvBnRelu(point_channels, image_channels))),
      p2r_fuse_(register_module("p2r_fuse", ConvBnRelu(2 * image_channels, image_channels))) {}

std::pair<at::Tensor, at::Tensor> Ffb6dFusionModuleImpl::forward(const at::Tensor& image, const at::Tensor& points,
                                                                 const at::Tensor& r2p, const at::Tensor& p2r) {
  const std::int64_t batch = image.size(0), channels = image.size(1), height = image.size(2), width = image.size(3);
  const std::int64_t pixels = height * width, num_points = points.size(2), k = r2p.size(2);
  // point→RGB: nearest_interpolation of the pre-conv'd point features at every pixel.
  const at::Tensor p2r_points = p2r_pre_(points.unsqueeze(3)).squeeze(3);  // B×C_r×N_p
  const at::Tensor p2r_index = p2r.reshape({batch, 1, pixels}).expand({batch, channels, pixels});
  const at::Tensor p2r_map = at::gather(p2r_points, 2, p2r_index).view({batch, channels, height, width});
  at::Tensor image_out = p2r_fuse_(at::cat({image, p2r_map}, 1));
  // RGB→point: random_sample (gather the k pixels, max over them), then the pre conv.
  const at::Tensor r2p_index = r2p.reshape({batch, 1, num_points * k}).expand({batch, channels, num_points * k});
  const at::Tensor gathered = at::gather(image.reshape({batch, channels, pixels}), 2, r2p_index);
  const at::Tensor pooled = std::get<0>(gathered.view({batch, channels, num_points, k}).max(3, /*keepdim=*/true));
  at::Tensor points_out = r2p_fuse_(at::cat({points.unsqueeze(3), r2p_pre_(pooled)}, 1)).squeeze(3);
  return {image_out, points_out};
}

config::OptionsSchema<Ffb6dOptions> Ffb6dSchema() { return {}; }

Ffb6dFusion::Ffb6dFusion(const Ffb6dOptions& /*options*/) {}

util::Result<nn::StageShape> Ffb6dFusion::BindImpl(const nn::StageShape& input) {
  const std::string label = StageLabel("fusion/ffb6d", input);
  bool encoder = true;
  int index = 0;
  if (!ParseStage(input.stage, encoder, index) || input.stage == "up3") {
    return util::InvalidArgument(label + ": FFB6D fusion indices exist only at the encoder stages ds0…ds3 and the "
                                 "decoder stages up0…up2 (docs/references.md §3.7)");
  }
  if (input.image_channels < 1 || input.point_channels < 1 || input.image_height < 1 || input.image_width < 1 ||
      input.num_points < 1) {
    return util::FailedPrecondition(label + ": needs both branches, got " + std::to_string(input.image_channels) +
                                    " image channels at " + std::to_string(input.image_height) + "×" +
                                    std::to_string(input.image_width) + " and " +
                                    std::to_string(input.point_channels) + " point channels for " +
                                    std::to_string(input.num_points) + " points");
  }
  encoder_ = encoder;
  index_ = index;
  bound_ = input;
  module_ = Ffb6dFusionModule(input.image_channels, input.point_channels);
  return input;
}

util::Result<std::pair<at::Tensor, at::Tensor>> Ffb6dFusion::FuseImpl(const at::Tensor& image_features,
                                                                      const at::Tensor& point_features,
                                                                      const nn::NetworkInput& input) {
  PV_CHECK_MSG(!module_.is_empty(), "fusion/ffb6d: Fuse before Bind");
  const std::string label = StageLabel("fusion/ffb6d", bound_);
  const bool image_ok = image_features.defined() && image_features.dim() == 4 &&
                        image_features.size(1) == bound_.image_channels &&
                        image_features.size(2) == bound_.image_height && image_features.size(3) == bound_.image_width;
  const bool points_ok =
      point_features.defined() && point_features.dim() == 3 && point_features.size(1) == bound_.point_channels &&
      point_features.size(2) == bound_.num_points && (!image_ok || point_features.size(0) == image_features.size(0));
  if (!image_ok || !points_ok) {
    return util::InvalidArgument(label + ": bound to image features B×" + std::to_string(bound_.image_channels) + "×" +
                                 std::to_string(bound_.image_height) + "×" + std::to_string(bound_.image_width) +
                                 " and point features B×" + std::to_string(bound_.point_channels) + "×" +
                                 std::to_string(bound_.num_points) + ", got " + ShapeText(image_features) + " and " +
                                 ShapeText(point_features));
  }
  const std::vector<at::Tensor>& r2p_all = encoder_ ? input.r2p_ds : input.r2p_up;
  const std::vector<at::Tensor>& p2r_all = encoder_ ? input.p2r_ds : input.p2r_up;
  const std::string r2p_name = std::string(encoder_ ? "r2p_ds[" : "r2p_up[") + std::to_string(index_) + "]";
  const std::string p2r_name = std::string(encoder_ ? "p2r_ds[" : "p2r_up[") + std::to_string(index_) + "]";
  if (static_cast<std::size_t>(index_) >= r2p_all.size() || static_cast<std::size_t>(index_) >= p2r_all.size()) {
    return util::InvalidArgument(label + ": the network input has no FFB6D fusion indices " + r2p_name + "/" +
                                 p2r_name + " (it has " + std::to_string(r2p_all.size()) +
                                 " stages of this kind); set preprocess.pyramid.fusion_indices: true");
  }
  const at::Tensor& r2p = r2p_all[static_cast<std::size_t>(index_)];
  const at::Tensor& p2r = p2r_all[static_cast<std::size_t>(index_)];
  const std::int64_t batch = image_features.size(0);
  const std::int64_t pixels = std::int64_t{bound_.image_height} * bound_.image_width;
  if (!r2p.defined() || r2p.dim() != 3 || r2p.size(0) != batch || r2p.size(1) != bound_.num_points ||
      r2p.size(2) < 1 || r2p.scalar_type() != at::kLong) {
    return util::InvalidArgument(label + ": " + r2p_name + " must be int64 " + std::to_string(batch) + "×" +
                                 std::to_string(bound_.num_points) + "×k (the nearest pixels of the stage's points), got " +
                                 ShapeText(r2p));
  }
  if (!p2r.defined() || p2r.dim() != 3 || p2r.size(0) != batch || p2r.size(1) != pixels || p2r.size(2) != 1 ||
      p2r.scalar_type() != at::kLong) {
    return util::InvalidArgument(label + ": " + p2r_name + " must be int64 " + std::to_string(batch) + "×" +
                                 std::to_string(pixels) + "×1 (the nearest point of each " +
                                 std::to_string(bound_.image_height) + "×" + std::to_string(bound_.image_width) +
                                 " pixel), got " + ShapeText(p2r) +
                                 " (the preprocess pyramid's strides must match the backbone's)");
  }
  return module_->forward(image_features, point_features, r2p, p2r);
}

std::shared_ptr<torch::nn::Module> Ffb6dFusion::module() const { return module_.ptr(); }

plugin::PluginInfo Ffb6dPluginInfo() {
  return plugin::MakePluginInfo<Ffb6dFusion, Ffb6dOptions>(
      "fusion/ffb6d",
      "FFB6D bidirectional fusion at one stage: RGB->point (max over the 16 nearest pixels in 3-D) and "
      "point->RGB (nearest point per pixel), Conv+BN+ReLU pre and fuse layers [FFB6D]",
      Ffb6dSchema(),
      // The preprocess must build the fusion indices; the pipeline checks it for every stage that
      // nests this block (a predictor's fusion list).
      plugin::Capabilities::Of({plugin::capability::kFusionIndices}, {}));
}

}  // namespace posevote::fusion
