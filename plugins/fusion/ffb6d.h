// fusion/ffb6d: [FFB6D]'s bidirectional fusion module at one encoder or decoder stage
// (`ffb6d/models/ffb6d.py`, docs/references.md §3.7). FFB6D places one at each of the 7 stages ds0…ds3 and
// up0…up2; in posevote that is one instance per stage in the YAML `fusion:` list (the existing
// mechanism: each block is bound to the shapes of its stage and finds its indices by that stage's
// name), see configs/ffb6d.yaml.
//
// Per stage, image features F_I ∈ B×C_r×H×W (H·W pixels of the stage's stride) and point features
// F_P ∈ B×C_p×N_p, with the geometry module's fusion indices of that stage
// (geometry::PointPyramid::FusionStage, nn::NetworkInput r2p_ds/p2r_ds for ds<l>, r2p_up/p2r_up
// for up<j>; built when preprocess.pyramid.fusion_indices is true):
//   r2p_idx  B×N_p×k  the k (16) nearest stage pixels (in 3-D) of each point
//   p2r_idx  B×(H·W)×1 the nearest stage point of each pixel
// Both directions read the *incoming* features (F_I, F_P), as the reference does:
//   point→RGB: P = gather_pixels(p2r_pre(F_P), p2r_idx) as B×C_r×H×W   (p2r_pre: C_p→C_r)
//              F_I' = p2r_fuse([F_I ‖ P])                              (p2r_fuse: 2C_r→C_r)
//   RGB→point: R = max over the k pixels of gather(F_I, r2p_idx)       B×C_r×N_p
//              F_P' = r2p_fuse([F_P ‖ r2p_pre(R)])                     (r2p_pre: C_r→C_p, r2p_fuse: 2C_p→C_p)
// Every conv is a 1×1 Conv2d (no bias) + BatchNorm2d + ReLU (pt_utils.Conv2d(bn=True), He-normal
// init; fusion::ConvBnRelu). Channel table at paper sizes (docs/references.md §3.7): encoder RGB
// [64,128,512,1024] / points [64,128,256,512], decoder RGB [256,64,64] / points [256,128,64]: the
// channels come from the bound stage, so a width-scaled backbone gets a matching block.
//
// Module names: r2p_pre, r2p_fuse, p2r_pre, p2r_fuse (each conv.*, bn.*); the reference's
// {ds,up}_fuse_{r2p,p2r}_{pre,fuse}_layers.<i> map to fusion.<stage>.<same> (docs/network.md).
// Bind refuses a stage without FFB6D indices (up3, or anything but ds<l>/up<j>) and a branch with
// no channels; Fuse returns kInvalidArgument naming the stage and the missing or misshapen
// index tensor (for example when the preprocess did not build the fusion indices).
// Thread-safety: see posevote/nn/interfaces.h.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <utility>

#include "fusion/dftr.h"
#include "posevote/config/schema.h"
#include "posevote/nn/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::fusion {

// The four Conv+BN+ReLU layers of one stage and the exchange above.
class Ffb6dFusionModuleImpl : public torch::nn::Module {
 public:
  Ffb6dFusionModuleImpl(std::int64_t image_channels, std::int64_t point_channels);
  // image: B×C_r×H×W, points: B×C_p×N_p, r2p: B×N_p×k int64 (< H·W), p2r: B×(H·W)×1 int64 (< N_p).
  // Returns (F_I', F_P'), the same shapes.
  std::pair<at::Tensor, at::Tensor> forward(const at::Tensor& image, const at::Tensor& points, const at::Tensor& r2p,
                                            const at::Tensor& p2r);

 private:
  ConvBnRelu r2p_pre_{nullptr}, r2p_fuse_{nullptr}, p2r_pre_{nullptr}, p2r_fuse_{nullptr};
};
TORCH_MODULE(Ffb6dFusionModule);

struct Ffb6dOptions {};
config::OptionsSchema<Ffb6dOptions> Ffb6dSchema();

class Ffb6dFusion final : public nn::FusionBlock {
 public:
  explicit Ffb6dFusion(const Ffb6dOptions& options);
  std::shared_ptr<torch::nn::Module> module() const override;
  // The bound module (null before Bind).
  Ffb6dFusionModule fusion() const { return module_; }

 private:
  util::Result<nn::StageShape> BindImpl(const nn::StageShape& input) override;
  util::Result<std::pair<at::Tensor, at::Tensor>> FuseImpl(const at::Tensor& image_features,
                                                           const at::Tensor& point_features,
                                                           const nn::NetworkInput& input) override;
  nn::StageShape bound_;
  bool encoder_ = true;  // ds<l> (r2p_ds/p2r_ds) or up<j> (r2p_up/p2r_up)
  int index_ = 0;        // l or j
  Ffb6dFusionModule module_{nullptr};
};

}  // namespace posevote::fusion
