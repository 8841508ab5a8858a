// The abstract interfaces of the learned plugin kinds (docs/architecture.md §2): backbone, fusion,
// head. They live in libposevote_nn, the only core library that links LibTorch.
//
// Tensors follow the reference code's layouts: images B×C×H×W (RGB, float 0–255, no
// normalisation), point features B×C×N, per-point outputs B×C×N. Index tensors are int64.
// Modules are used in eval mode under NoGradGuard for inference; Forward is not thread-safe with
// respect to a module in training mode (batch-norm statistics), and is safe from several threads
// in eval mode.
//
// How predictor/learned drives them (stage by stage, so that fusion blocks sit between stages):
//   rgb_state = rgb_backbone.Begin(input);  point_state = point_backbone.Begin(input);
//   for stage in shared stage names ("ds0".."ds3", "up0".."up3"):
//     rgb_backbone.RunStage(stage, input, rgb_state); point_backbone.RunStage(stage, input, point_state);
//     if a fusion block is configured at `stage`:
//       (rgb_state.features, point_state.features) = block.Fuse(rgb_state.features, point_state.features, input)
//   fused = final_fusion.Fuse(rgb_state.features, point_state.features, input).second   // B×C×N
//   head.Forward(fused)
// Every module is bound to its shapes once, at composition time (Bind), so that a mismatch is an
// error that names both stages before the first frame.
//
// Errors: nothing here throws. Bind, Begin, RunStage, Fuse and Forward are non-virtual: each runs
// the plugin's override (BindImpl, BeginImpl, RunStageImpl, FuseImpl, ForwardImpl) inside
// GuardPluginCall, which turns an exception escaping it (a c10::Error from a torch op on a bad
// shape or dtype, CUDA out of memory, std::bad_alloc) into a Status that names the plugin key and
// the stage. An override reports the bad inputs it checks itself as a Status (kInvalidArgument)
// and never throws.
#pragma once

#include <exception>
#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <ATen/core/Tensor.h>

#include "posevote/plugin/plugin.h"
#include "posevote/util/status.h"

namespace torch::nn {
class Module;
}  // namespace torch::nn

namespace posevote::nn {

// "[2, 9, 2048] Float", or "undefined": a tensor's sizes and element type for error messages.
std::string TensorText(const at::Tensor& t);

// The Status for an exception that escaped `plugin`'s torch code at `stage`: "<key> at stage
// '<stage>': torch error: <message without the C++ backtrace>" ("error: " for one not from torch).
// kResourceExhausted for an out-of-memory error (c10::OutOfMemoryError, std::bad_alloc),
// kInternal otherwise. A plugin made without the registry (a test constructing it directly) has
// no key and is named "<kind> plugin".
util::Status PluginCallError(const plugin::Plugin& plugin, std::string_view kind, std::string_view stage,
                             const std::exception& error);

// Runs `body` (returning util::Status or util::Result<T>) and returns its outcome, or
// PluginCallError's Status when it throws: the one place where the learned kinds' exceptions stop.
// Costs nothing on the normal path (no allocation; the try block is zero-cost).
template <typename Body>
auto GuardPluginCall(const plugin::Plugin& plugin, std::string_view kind, std::string_view stage, Body&& body)
    -> decltype(body()) {
  try {
    return body();
  } catch (const std::exception& e) {
    return PluginCallError(plugin, kind, stage, e);
  } catch (...) {
    return PluginCallError(plugin, kind, stage, std::runtime_error("an exception not derived from std::exception"));
  }
}

// One batch of network inputs, built from Observations (the reference loader's dict,
// docs/references.md §1.1). Level i of the point pyramid has N_i points; level 0 is the sampled cloud.
struct NetworkInput {
  at::Tensor rgb;                         // B×3×H×W float, 0–255
  at::Tensor cloud;                       // B×9×N float: xyz (m, camera frame), rgb 0–255, unit normal
  at::Tensor choose;                      // B×N int64: flat pixel index row·W + col of each point
  std::vector<at::Tensor> xyz;            // per level: B×N_i×3 float
  std::vector<at::Tensor> neighbours;     // per level: B×N_i×k int64, kNN within the level
  std::vector<at::Tensor> pool;           // per level: B×N_{i+1}×k int64, kNN rows of the kept points
  std::vector<at::Tensor> interp;         // per level: B×N_i×1 int64, 1-NN into level i+1
  // [FFB6D] fusion indices (docs/references.md §3.7), empty unless the preprocess asked for them.
  std::vector<at::Tensor> r2p_ds, p2r_ds, r2p_up, p2r_up;
};

// The shapes a module is bound to; channels 0 where a branch is absent.
struct StageShape {
  std::string stage;       // "ds0".."ds3", "up0".."up3", "final"
  int image_channels = 0;
  int image_height = 0;
  int image_width = 0;
  int point_channels = 0;
  int num_points = 0;
};

// Base of the learned kinds: each owns a torch module tree (parameters and buffers by name).
class LearnedPlugin : public plugin::Plugin {
 public:
  ~LearnedPlugin() override;
  // The module holding every parameter and buffer of this plugin (for train/eval, devices,
  // optimisers and checkpoints). Valid after Bind.
  virtual std::shared_ptr<torch::nn::Module> module() const = 0;
};

// kind "backbone": image or point feature extractor.
class FeatureExtractor : public LearnedPlugin {
 public:
  static constexpr std::string_view kKind = "backbone";
  ~FeatureExtractor() override;

  // Per-batch state threaded through the stages: the current features and the skips the
  // decoder needs. Opaque to everything but the backbone that made it, except `features`, which
  // fusion blocks replace between stages (same shape).
  struct State {
    at::Tensor features;
    std::vector<at::Tensor> skips;
  };

  // true for the image branch (features B×C×H×W), false for the point branch (B×C×N).
  virtual bool is_image() const = 0;
  // Builds the modules for inputs of this size (image H×W, N sampled points, pyramid levels);
  // an error says which param does not fit (for example a width that makes 0 channels).
  // BindImpl under GuardPluginCall (stage "bind").
  util::Status Bind(int image_height, int image_width, int num_points);
  // Stage names in execution order and the shape after each (valid after Bind).
  virtual std::vector<StageShape> Stages() const = 0;
  // Whether `input` has the shapes this module is bound to and the structure it needs (for
  // example the point branch's `levels` against the pyramid's level count); the error names the
  // param and the input field. Cheap (shapes only); Begin runs it first, once per batch.
  // Default: no requirement beyond what BeginImpl checks itself.
  virtual util::Status CheckInput(const NetworkInput& input) const;
  // Runs the stem (before the first stage): CheckInput, then BeginImpl under GuardPluginCall
  // (stage "begin"). Errors: CheckInput's Status, BeginImpl's, or a caught torch error.
  util::Result<State> Begin(const NetworkInput& input);
  // Runs one stage in place on `state` (RunStageImpl under GuardPluginCall). On an error `state`
  // is unspecified.
  util::Status RunStage(const std::string& stage, const NetworkInput& input, State& state);

 protected:
  virtual util::Status BindImpl(int image_height, int image_width, int num_points) = 0;
  virtual util::Result<State> BeginImpl(const NetworkInput& input) = 0;
  virtual util::Status RunStageImpl(const std::string& stage, const NetworkInput& input, State& state) = 0;
};

// kind "fusion": exchanges information between one image stage and one point stage (dftr,
// ffb6d), or, as the final fusion, gathers image features at the sampled pixels and combines
// them with the point features (densefusion, concat).
class FusionBlock : public LearnedPlugin {
 public:
  static constexpr std::string_view kKind = "fusion";
  ~FusionBlock() override;
  // Binds to the shapes of the stage it is inserted at and returns the output shapes (the same
  // for a stage block; image_channels 0 and point_channels = fused width for a final fusion).
  // An incompatibility (token counts of a positional embedding, missing fusion indices) is an
  // error that names the stage. Runs BindImpl under GuardPluginCall and remembers input.stage
  // for the messages of Fuse.
  util::Result<StageShape> Bind(const StageShape& input);
  // Returns the updated (image, point) features; a final fusion returns (undefined, B×C×N).
  // FuseImpl under GuardPluginCall (the stage is the one given to Bind). Errors: features or
  // indices of other shapes than the bound ones (kInvalidArgument naming the stage), a caught
  // torch error.
  util::Result<std::pair<at::Tensor, at::Tensor>> Fuse(const at::Tensor& image_features,
                                                       const at::Tensor& point_features, const NetworkInput& input);

 protected:
  virtual util::Result<StageShape> BindImpl(const StageShape& input) = 0;
  virtual util::Result<std::pair<at::Tensor, at::Tensor>> FuseImpl(const at::Tensor& image_features,
                                                                   const at::Tensor& point_features,
                                                                   const NetworkInput& input) = 0;

 private:
  std::string stage_ = "unbound";  // the stage of the last Bind, for error messages
};

// kind "head": fused per-point features → segmentation logits, K+1 offsets, confidences.
class VectorFieldHead : public LearnedPlugin {
 public:
  static constexpr std::string_view kKind = "head";
  ~VectorFieldHead() override;
  struct Output {
    at::Tensor seg_logits;   // B×(num_classes)×N
    at::Tensor offsets;      // B×(K+1)×N×3, offset = point − keypoint (m); the center is the last row
    at::Tensor confidences;  // B×(K+1)×N, sigmoid, in (0, 1)
  };
  // Number of keypoint fields K (without the center), as configured.
  virtual int num_keypoints() const = 0;
  // Builds the modules for `in_channels` fused channels per point and `num_classes` segmentation
  // classes (BindImpl under GuardPluginCall, stage "bind").
  util::Status Bind(int in_channels, int num_classes);
  // ForwardImpl under GuardPluginCall (stage "head"). Errors: features of another width than the
  // bound one (kInvalidArgument), a caught torch error.
  util::Result<Output> Forward(const at::Tensor& fused_features);

 protected:
  virtual util::Status BindImpl(int in_channels, int num_classes) = 0;
  virtual util::Result<Output> ForwardImpl(const at::Tensor& fused_features) = 0;
};

}  // namespace posevote::nn
