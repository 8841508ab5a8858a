#include "learned/learned.h"

#include <torch/torch.h>

#include <cstdio>
#include <filesystem>

#include "learned/register.h"
#include "posevote/nn/batch_norm_layers.h"
#include "posevote/nn/input.h"
#include "posevote/nn/runtime.h"

namespace posevote::learned {

namespace {
// A boolean param of the head (`center`, `confidence`); true when the head has no such param
// (the VectorFieldHead contract: K keypoints + the center, with confidences).
bool HeadFlag(const config::ComponentConfig& head, const char* key) {
  if (!head.params.is_map()) return true;
  const config::ConfigNode* n = head.params.Find(key);
  if (n == nullptr || !n->is_scalar()) return true;
  return n->AsBool().value_or(true);
}
// Makes every BatchNorm layer of `root` normalise with the statistics of its own input (batch
// statistics, as in training) and never touch its saved statistics: track_running_stats goes off,
// so torch's forward takes the batch-statistics branch, and the layer's running_mean / running_var
// members are cleared, so there is nothing to update (the registered buffers keep the saved
// values). Several threads may then run the forward at once, as in eval mode. The layer count.
int UseInputBatchNormStatistics(torch::nn::Module& root) {
  return nn::ForEachBatchNorm(root, [](auto& bn) {
    bn.options.track_running_stats(false);
    bn.running_mean = at::Tensor();
    bn.running_var = at::Tensor();
  });
}
}  // namespace

config::OptionsSchema<LearnedPredictor::Options> LearnedPredictor::Schema() {
  config::OptionsSchema<Options> s;
  s.Add("weights", &Options::weights)
      .Help("network weights file; empty = randomly initialised (seeded), predictions are then meaningless");
  s.Add("weights_format", &Options::weights_format)
      .Choices({{"posevote", WeightsFormat::kPosevote}, {"reference", WeightsFormat::kReference}})
      .Help("posevote: a checkpoint written by posevote train; reference: a PyTorch state_dict of the DFTr code");
  nn::AddNetworkSpecs(s);
  s.Add("device", &Options::device).Choices({{"cpu", Device::kCpu}, {"cuda", Device::kCuda}}).Help("where the network runs");
  s.Add("num_threads", &Options::num_threads).Min(0).Help("OpenBLAS threads; 0 = the process thread policy (docs/blas.md)");
  s.Add("seed", &Options::seed).Min(0).Help("initialisation seed (used when weights is empty)");
  s.Add("precision", &Options::precision)
      .Choices({{"float32", Precision::kFloat32}, {"bf16", Precision::kBf16}})
      .Help("float32, or bf16: the forward under torch's CPU autocast in bfloat16 (needs AVX-512 BF16; inference only)");
  s.Add("batchnorm", &Options::batchnorm)
      .Choices({{"running", BatchNormStatistics::kRunning}, {"frame", BatchNormStatistics::kFrame}})
      .Help("BatchNorm statistics at inference: running (saved in the weights) or frame (the frame's own, as in training)");
  s.Rule("precision bf16 needs device cpu", {"precision", "device"}, [](const Options& o) {
    return o.precision == Precision::kBf16 && o.device != Device::kCpu
               ? std::string("precision bf16 is implemented for device cpu only, got device cuda")
               : std::string();
  });
  return s;
}

util::Result<std::unique_ptr<LearnedPredictor>> LearnedPredictor::Create(const Options& options) {
  PV_RETURN_IF_ERROR(Schema().Validate(options, "predictor/learned"));
  std::unique_ptr<LearnedPredictor> p(new LearnedPredictor(options));
  if (options.precision == Precision::kBf16) {
    if (const std::string why = nn::Bf16Unavailable(); !why.empty()) {
      return util::FailedPrecondition("predictor/learned: precision bf16 needs AVX-512 BF16 and oneDNN, but " + why +
                                      "; use precision: float32");
    }
  }
  if (options.device == Device::kCuda && !torch::cuda::is_available()) {
    return util::FailedPrecondition("predictor/learned: device cuda requested, but torch has no CUDA device here");
  }
  if (!options.weights.empty()) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(options.weights, ec)) {
      return util::NotFound("predictor/learned: weights file '" + options.weights + "' does not exist");
    }
  }
  nn::ConfigureTorchRuntime(options.num_threads);
  auto registry = nn::ComponentRegistry();
  if (!registry.ok()) return util::Status(registry.status().code(), "predictor/learned: " + registry.status().message());
  auto network = nn::Network::Create(options, **registry, static_cast<std::uint64_t>(options.seed));
  if (!network.ok()) return network.status();
  p->network_ = std::move(network).value();
  std::string origin;
  if (options.weights.empty()) {
    origin = "WARNING: no weights, randomly initialised (seed " + std::to_string(options.seed) +
             "): its predictions are meaningless";
    std::fprintf(stderr, "warning: predictor/learned: %s\n", origin.c_str());
  } else if (options.weights_format == WeightsFormat::kPosevote) {
    if (util::Status s = p->network_->Load(options.weights); !s.ok()) return s;
    origin = "weights " + options.weights;
  } else {
    auto report = p->network_->ImportReferenceStateDict(options.weights);
    if (!report.ok()) return report.status();
    origin = "reference weights " + options.weights + " (" + std::to_string(report->loaded.size()) + " tensors)";
  }
  p->network_->to(torch::Device(options.device == Device::kCuda ? torch::kCUDA : torch::kCPU));
  p->network_->eval();
  if (options.batchnorm == BatchNormStatistics::kFrame) {
    const int layers = UseInputBatchNormStatistics(*p->network_->module());
    origin += "; BatchNorm on each frame's own statistics (" + std::to_string(layers) + " layers)";
  }
  p->description_ = "predictor/learned: " + options.rgb_backbone.type + " + " + options.point_backbone.type + ", " +
                    std::to_string(options.fusion.size()) + " fusion blocks, " + options.final_fusion.type + ", " +
                    options.head.type + "; " + std::to_string(p->network_->num_parameters()) + " parameters; " +
                    origin;
  return p;
}

std::vector<std::string> LearnedPredictor::Provides() const {
  std::vector<std::string> p = {std::string(plugin::capability::kLabels), std::string(plugin::capability::kOffsets),
                                std::string(plugin::capability::kOffsetMagnitude)};
  if (HeadFlag(options_.head, "confidence")) p.emplace_back(plugin::capability::kConfidence);
  if (HeadFlag(options_.head, "center")) p.emplace_back(plugin::capability::kCenter);
  return p;
}

util::Result<pipeline::FieldPrediction> LearnedPredictor::Predict(const pipeline::Frame& frame,
                                                                  const pipeline::Observation& observation,
                                                                  const pipeline::ObjectSet& /*objects*/) const {
  const nn::NetworkConfig& c = network_->config();
  const std::string where = "predictor/learned (frame '" + frame.frame_id + "')";
  if (observation.height != c.image_height || observation.width != c.image_width) {
    return util::InvalidArgument(where + ": the network is built for " + std::to_string(c.image_height) + "×" +
                                 std::to_string(c.image_width) + " images (params image_height/image_width), the frame is " +
                                 std::to_string(observation.height) + "×" + std::to_string(observation.width));
  }
  if (observation.points.rows() != c.num_points) {
    return util::InvalidArgument(where + ": the network is built for " + std::to_string(c.num_points) +
                                 " points (params.num_points), the observation has " +
                                 std::to_string(observation.points.rows()) + " (preprocess.num_points)");
  }
  auto built = nn::BuildNetworkInput(observation, frame.rgb);
  if (!built.ok()) return util::Status(built.status().code(), where + ": " + built.status().message());
  at::NoGradGuard no_grad;
  nn::NetworkInput input = options_.device == Device::kCuda ? nn::NetworkInputTo(*built, torch::Device(torch::kCUDA))
                                                     : std::move(built).value();
  util::Result<nn::VectorFieldHead::Output> forward = [&] {
    const nn::ScopedBf16Autocast autocast(options_.precision == Precision::kBf16);
    return network_->Forward(input);
  }();
  if (!forward.ok()) return util::Status(forward.status().code(), where + ": " + forward.status().message());
  const nn::VectorFieldHead::Output& out = *forward;
  const int n = c.num_points;
  const at::Tensor probs = torch::softmax(out.seg_logits[0].to(torch::kCPU, torch::kFloat), 0);  // C×N
  const auto [best, label] = probs.max(0);
  const at::Tensor offsets = out.offsets[0].to(torch::kCPU, torch::kFloat).contiguous();          // F×N×3
  const int fields = static_cast<int>(offsets.size(0));
  // Without confidences (head confidence: false) FieldPrediction's empty list means "all 1".
  const at::Tensor conf = out.confidences.defined()
                              ? out.confidences[0].to(torch::kCPU, torch::kFloat).clamp_min(1e-6).contiguous()  // F×N
                              : torch::ones({fields, n});
  pipeline::FieldPrediction pred;
  pred.num_keypoints = network_->num_keypoints();
  pred.has_center = fields == pred.num_keypoints + 1;
  if (fields != pred.num_fields() || offsets.size(1) != n || conf.size(0) != fields || conf.size(1) != n) {
    return util::Internal(where + ": head output of unexpected shape");
  }
  pred.offsets_have_magnitude = true;
  const at::Tensor label64 = label.to(torch::kInt64).contiguous();
  const at::Tensor best_c = best.contiguous();
  const std::int64_t* lp = label64.data_ptr<std::int64_t>();
  const float* bp = best_c.data_ptr<float>();
  pred.labels.assign(lp, lp + n);
  pred.label_scores.assign(bp, bp + n);
  pred.offsets.resize(fields);
  if (out.confidences.defined()) pred.confidences.resize(fields);
  const float* op = offsets.data_ptr<float>();
  const float* cp = conf.data_ptr<float>();
  for (int f = 0; f < fields; ++f) {
    pred.offsets[f] = Eigen::Map<const Points3f>(op + static_cast<std::ptrdiff_t>(f) * n * 3, n, 3);
    if (out.confidences.defined()) pred.confidences[f] = Eigen::Map<const Eigen::VectorXf>(cp + static_cast<std::ptrdiff_t>(f) * n, n);
  }
  return pred;
}

plugin::PluginInfo LearnedPredictorPluginInfo() {
  const config::OptionsSchema<LearnedPredictor::Options> schema = LearnedPredictor::Schema();
  plugin::PluginInfo info;
  info.key = "predictor/learned";
  info.description =
      "the DFTr-style network (backbones, fusion blocks at named stages, final fusion, head) in LibTorch";
  info.schema = schema.shared_schema();
  // As Provides() and Requires(): a head flag counts unless it is false (HeadFlag).
  namespace cap = plugin::capability;
  info.capabilities = plugin::Capabilities::Of({}, {cap::kLabels, cap::kOffsets, cap::kOffsetMagnitude});
  info.capabilities.ProvidesUnless("head.params.confidence", "false", {cap::kConfidence})
      .ProvidesUnless("head.params.center", "false", {cap::kCenter});
  info.factory = [schema](const config::ConfigNode& params) -> util::Result<std::unique_ptr<plugin::Plugin>> {
    auto created = LearnedPredictor::Create(schema.Read(params));
    if (!created.ok()) return created.status();
    return std::unique_ptr<plugin::Plugin>(std::move(created).value());
  };
  return info;
}

}  // namespace posevote::learned
