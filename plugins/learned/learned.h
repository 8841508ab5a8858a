// predictor/learned: Observation → FieldPrediction through nn::Network (posevote/nn/network.h),
// composed from the params' components (docs/architecture.md §4):
//
//   predictor:
//     type: predictor/learned
//     params:
//       weights: models/dftr-tiny.pt     # "" = randomly initialised (seeded): a warning
//       rgb_backbone: {type: backbone/resnet34_psp, params: {...}}
//       point_backbone: {type: backbone/randla, params: {...}}
//       fusion: [{at: ds3, type: fusion/dftr, params: {...}}, ...]
//       final_fusion: {type: fusion/densefusion}
//       head: {type: head/keypoint_offsets, params: {...}}
//       image_height: 480, image_width: 640, num_points: 12800, num_classes: 22
//
// Predict: the frame's RGB image and the observation's points, colours, normals and pyramid
// become an nn::NetworkInput (nn/input.h), the network runs in eval mode under NoGradGuard on
// `device`, and per point: label = argmax of the segmentation logits (class c = object id c,
// 0 = background), label_score = its softmax probability, offsets (point − keypoint, metres) and
// sigmoid confidences of the K keypoints and the center. The observation must match the sizes
// the network was built for (image_height × image_width, num_points; the preprocess must build
// normals and the pyramid); a mismatch is an error naming both values.
//
// Components come from nn::ComponentRegistry() (the plugin search path, or the registry an app
// set with nn::SetComponentRegistry). Construction applies the process's thread policy
// (nn::ConfigureTorchRuntime; num_threads > 0 sets OpenBLAS's threads).
//
// Thread-safety: Predict may run from several threads (eval mode, no grad; autocast is per thread).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/nn/network.h"
#include "posevote/pipeline/interfaces.h"

namespace posevote::learned {

class LearnedPredictor final : public pipeline::FieldPredictor {
 public:
  enum class WeightsFormat { kPosevote, kReference };
  enum class Device { kCpu, kCuda };
  enum class Precision { kFloat32, kBf16 };
  enum class BatchNormStatistics { kRunning, kFrame };
  struct Options : nn::NetworkConfig {
    std::string weights;                    // checkpoint path; "" = random initialisation
    WeightsFormat weights_format = WeightsFormat::kPosevote;  // posevote (our checkpoint) | reference (PyTorch state_dict)
    Device device = Device::kCpu;           // cpu | cuda
    int num_threads = 0;                    // OpenBLAS threads; 0 = the process thread policy (util/thread_policy.h)
    int seed = 0;                           // initialisation seed (matters only without weights)
    // float32 | bf16: bf16 runs the forward under torch's CPU autocast in bfloat16 (convolutions,
    // linear layers, matrix products and attention through oneDNN; BatchNorm, softmax and the
    // index gathers stay float32), inference only; refused on a CPU without AVX-512 BF16.
    Precision precision = Precision::kFloat32;
    // running | frame: BatchNorm layers normalise with the running statistics saved in the
    // weights (eval mode, torch's default), or with the statistics of the frame itself, as in
    // training (batch statistics of a batch of one; the saved statistics are then unused and never
    // changed). `frame` suits networks trained with small batches, whose running statistics can
    // describe no single frame (docs/training.md, "BatchNorm at inference").
    BatchNormStatistics batchnorm = BatchNormStatistics::kRunning;
  };
  static config::OptionsSchema<Options> Schema();

  // Builds the network, loads the weights. Errors name the component or the weights file.
  static util::Result<std::unique_ptr<LearnedPredictor>> Create(const Options& options);

  util::Result<pipeline::FieldPrediction> Predict(const pipeline::Frame& frame,
                                                  const pipeline::Observation& observation,
                                                  const pipeline::ObjectSet& objects) const override;
  // It requires nothing itself; what its fusion blocks need of the preprocess (fusion/ffb6d: the
  // fusion indices) their own plugins declare, and Pipeline::Compose checks it.
  std::vector<std::string> Provides() const override;

  // One line: the network, its parameter count and where its weights came from (with a warning
  // when they are random).
  const std::string& description() const { return description_; }
  nn::Network& network() const { return *network_; }

 private:
  explicit LearnedPredictor(const Options& options) : options_(options) {}
  Options options_;
  std::unique_ptr<nn::Network> network_;
  std::string description_;
};

}  // namespace posevote::learned
