// nn::Network: the learned predictor's network composed from its YAML components
// (docs/architecture.md §4): an image backbone, a point backbone, fusion blocks at named stages, a final
// fusion and a head, each `{type: kind/name, params: {...}}` created through the plugin registry
// and bound to the input shapes (image H×W, N points, num_classes) once, at composition time.
//
// Composition checks (Create), each error naming both sides:
//   - the two backbones must list the same stage names in the same order;
//   - every fusion block's `at` must be one of those stages, at most one block per stage;
//   - each block is bound to the shapes of both branches at its stage, and its returned shapes
//     must equal them (a stage block must not change the shapes);
//     e.g. "fusion[1] (fusion/dftr at up0): expects 19400 tokens, rgb_backbone up0 gives
//     120×160 + point_backbone 200";
//   - the final fusion is bound to the last stage of both branches (stage "final") and the head
//     to the final fusion's point_channels.
//
// Forward runs the stage loop of nn/interfaces.h. Tensors as in interfaces.h: B×3×H×W images,
// B×C×N point features; the output is the head's (seg logits B×num_classes×N, offsets
// B×(K+1)×N×3 with offset = point − keypoint in metres, sigmoid confidences B×(K+1)×N).
//
// Parameters and buffers (module()) are named by role:
//   rgb_backbone.*, point_backbone.*, fusion.<stage>.* (e.g. fusion.ds3.*), final_fusion.*, head.*
// followed by the component's own module names.
//
// Checkpoints (Save/Load): a torch pickle archive (torch::pickle_save; torch.load reads it) of a
// dict {"format": "posevote-checkpoint-1", "config": <network config YAML>, "tensors": {name:
// tensor}} with every parameter and buffer. Load refuses a file whose config differs from this
// network's, naming the first differing component, and a tensor set that differs (missing,
// unexpected, or shape-mismatched names are listed).
//
// Reference import (ImportReferenceStateDict): a PyTorch state_dict saved by the DFTr / FFB6D /
// PVN3D code (`torch.save(model.state_dict())`, or a dict holding it under "model_state" /
// "state_dict") is renamed by the table in docs/network.md (ReferenceNameCandidates: the first
// meaning of a name that this network has) and copied in; every missing, unexpected or
// shape-mismatched tensor is reported by name, and the tensors of modules the reference builds but
// never uses (ReferenceNameSkipped) are listed as skipped.
//
// Ownership: a Network owns its components; module() shares the root module (the components'
// modules are registered under it). Thread-safety: Forward in eval mode under NoGradGuard may run
// from several threads at once; everything else (train(), Load, Forward in training mode, the
// timing hook) is single-threaded.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include <ATen/core/Tensor.h>

#include "posevote/config/node.h"
#include "posevote/config/schema.h"
#include "posevote/nn/interfaces.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/status.h"

namespace posevote::io {
struct TorchFile;
struct TorchTensor;
}  // namespace posevote::io

namespace posevote::nn {

// A dense CPU tensor of a tensor record that io::ReadTorchFile read (dtype, shape and values as
// in the file; the strided view copied out of its storage).
at::Tensor TensorFromRecord(const io::TorchFile& file, const io::TorchTensor& record);

// The components and the shapes they are bound to.
struct NetworkConfig {
  config::ComponentConfig rgb_backbone;              // kind backbone, is_image() == true
  config::ComponentConfig point_backbone;            // kind backbone, is_image() == false
  std::vector<config::ComponentConfig> fusion;       // kind fusion; extra: {at: <stage>}
  config::ComponentConfig final_fusion;              // kind fusion (densefusion, concat)
  config::ComponentConfig head;                      // kind head
  int image_height = 480;                            // H of the image the network sees
  int image_width = 640;                             // W
  int num_points = 12800;                            // N sampled points
  int num_classes = 22;                              // segmentation classes, 0 = background
};

// The config as YAML text (resolved params; marks dropped): what a checkpoint stores and
// compares. Two configs are the same network iff their texts are equal.
std::string NetworkConfigText(const NetworkConfig& config);

// The NetworkConfig of a predictor/learned params map that its schema resolved (for example
// LoadPipelineConfig(...).options.predictor.params): the component keys and the four sizes.
// Errors: kInvalidArgument naming a missing or malformed key.
util::Result<NetworkConfig> NetworkConfigFromParams(const config::ConfigNode& resolved_params);

// Declares NetworkConfig's keys in the schema of an Options struct derived from NetworkConfig
// (predictor/learned, `posevote train`): rgb_backbone, point_backbone (kind backbone), fusion
// (kind fusion, item key `at`: one of ds0..ds3, up0..up3), final_fusion (kind fusion), head (kind
// head), image_height, image_width, num_points, num_classes. Defined below.
template <typename Options>
void AddNetworkSpecs(config::OptionsSchema<Options>& schema);

// Shape of one stage on both branches.
struct StageShapes {
  std::string stage;
  StageShape rgb;
  StageShape point;
  std::string fusion_key;  // "" when no block sits at this stage
};

// Wall time of one Forward, in execution order: "begin", each stage name (backbones + its
// fusion block), "final_fusion", "head". Milliseconds.
using StageTimingHook = std::function<void(const std::string& stage, double ms)>;

class Network {
 public:
  // Creates every component through `registry` (Interface::kKind checked), binds it to the
  // shapes and runs the composition checks above. Parameters are initialised by the components
  // after torch::manual_seed(seed). Errors: kNotFound for an unknown plugin, kInvalidArgument
  // for a composition problem (message as described in the file comment).
  static util::Result<std::unique_ptr<Network>> Create(const NetworkConfig& config, const plugin::Registry& registry,
                                                       std::uint64_t seed = 0);
  ~Network();
  Network(const Network&) = delete;
  Network& operator=(const Network&) = delete;

  // The stage loop of nn/interfaces.h. Errors: kInvalidArgument for an image or cloud of other
  // sizes than the bound ones; the first component's error otherwise (its own input checks, or a
  // caught torch error naming the plugin key and the stage: nn::GuardPluginCall).
  util::Result<VectorFieldHead::Output> Forward(const NetworkInput& input);

  // The root module: every parameter and buffer, named by role (file comment).
  std::shared_ptr<torch::nn::Module> module() const;
  void train(bool on = true);
  void eval() { train(false); }
  bool is_training() const;
  // Moves every parameter and buffer to `device`.
  void to(const at::Device& device);
  std::int64_t num_parameters() const;

  // Optional per-stage timing of Forward (synchronous; adds a device synchronisation per stage
  // on CUDA). nullptr switches it off.
  void set_timing_hook(StageTimingHook hook);

  const NetworkConfig& config() const { return config_; }
  const std::string& config_text() const { return config_text_; }
  const std::vector<StageShapes>& stages() const { return stages_; }
  int num_keypoints() const;
  int num_classes() const { return config_.num_classes; }
  // Components (valid for the life of the Network).
  FeatureExtractor& rgb_backbone() { return *rgb_; }
  FeatureExtractor& point_backbone() { return *point_; }
  VectorFieldHead& head() { return *head_; }

  // Every parameter and buffer by name (module()'s named_parameters + named_buffers).
  std::map<std::string, at::Tensor> NamedTensors() const;

  // Checkpoint I/O (file comment). Errors name the file: kIoError (cannot read/write),
  // kParseError (not a posevote checkpoint: truncated, garbage, another format),
  // kInvalidArgument (config or tensor set does not match this network; the message names the
  // differing component / tensors).
  util::Status Save(const std::string& path) const;
  util::Status Load(const std::string& path);

  // What a reference import did.
  struct ImportReport {
    std::vector<std::string> loaded;       // our names that received a tensor
    std::vector<std::string> missing;      // our names no reference tensor mapped to
    std::vector<std::string> unexpected;   // reference names that map to nothing of ours
    std::vector<std::string> mismatched;   // "ref → ours: ref shape [..] vs ours [..]"
    std::vector<std::string> skipped;      // reference names deliberately ignored (num_batches_tracked, ...)
    std::string format;                    // "zip, pickle protocol 2" (file imports)
    std::string state_dict_at;             // "'model_state'" or "the top level" (file imports)
    std::vector<std::string> other_entries;  // the checkpoint's other entries: "epoch: int 3", …
    bool complete() const { return missing.empty() && unexpected.empty() && mismatched.empty(); }
    std::string Summary() const;           // one line per problem, then counts
  };
  // Reads a PyTorch state_dict (.pt/.pth) and copies every tensor whose mapped name and shape
  // match. Without `allow_partial` an incomplete import is an error (kInvalidArgument with the
  // Summary) and nothing is copied; with it the matching tensors are copied and the report says
  // what was not. Errors name the file (kIoError / kParseError as for Load).
  util::Result<ImportReport> ImportReferenceStateDict(const std::string& path, bool allow_partial = false);
  // The same on tensors already read, named as in the reference state_dict (`module.` prefixes
  // allowed); `where` names their source in errors.
  util::Result<ImportReport> ImportReferenceTensors(const std::vector<std::pair<std::string, at::Tensor>>& entries,
                                                    const std::string& where, bool allow_partial = false);

 private:
  Network() = default;
  struct FusionAt {
    std::string stage;
    std::unique_ptr<FusionBlock> block;
  };
  NetworkConfig config_;
  std::string config_text_;
  // Per component type: its schema's default params (name → YAML node). Load accepts a checkpoint
  // whose recorded params lack a param that this config has at its default (a param added to a
  // plugin after the checkpoint was written, e.g. resnet34_psp's `final`).
  std::map<std::string, std::map<std::string, config::ConfigNode>> param_defaults_;
  // config_text_ with such params dropped where `checkpoint_text` lacks them.
  std::string ConfigTextAs(const std::string& checkpoint_text) const;
  std::unique_ptr<FeatureExtractor> rgb_;
  std::unique_ptr<FeatureExtractor> point_;
  std::vector<FusionAt> fusion_;  // by stage order
  std::unique_ptr<FusionBlock> final_;
  std::unique_ptr<VectorFieldHead> head_;
  std::shared_ptr<torch::nn::Module> root_;
  std::vector<StageShapes> stages_;
  StageTimingHook timing_hook_;
};

// The documented mapping (docs/network.md) from a reference (DFTr / FFB6D / PVN3D) state_dict name
// to ours; "" when the name has no counterpart. Exposed for the docs and tests.
std::string ReferenceNameMap(const std::string& reference_name);
// Every meaning of a reference name, ReferenceNameMap's first: the FFB6D fusion lists
// ({ds,up}_fuse_{r2p,p2r}_{pre,fuse}_layers.<i>) name fusion.<ds|up><i>.<r2p|p2r>_<pre|fuse> in an
// FFB6D network and DFTr's wrapper at ds3/up0 in a DFTr one. Empty when there is none. The import
// uses the first candidate this network has.
std::vector<std::string> ReferenceNameCandidates(const std::string& reference_name);
// Why a reference tensor has no counterpart on purpose: a module the reference builds but whose
// output none of its forward's results depends on (PVN3D's cnn.model.feats.fc, .final_seg,
// .classifier); "" for every other name. The import lists such tensors as skipped, with the reason.
std::string ReferenceNameSkipped(const std::string& reference_name);

// The registry predictor/learned creates its components from: the one set with
// SetComponentRegistry, else (first use) a process-wide registry filled by a plugin::Loader from
// plugin::PluginSearchPath({}) (POSEVOTE_PLUGIN_PATH, build tree, install prefix). Plugin
// factories do not receive a registry, hence this. Thread-safe; the returned registry lives for
// the process.
util::Result<const plugin::Registry*> ComponentRegistry();
// Makes ComponentRegistry() return `registry` (not owned; must outlive every later Create;
// nullptr restores the default). Call before composing pipelines (for example from the app
// after it loaded the config's plugin_path).
void SetComponentRegistry(const plugin::Registry* registry);

// ---- implementation of the template --------------------------------------------------------
namespace detail {
// The item keys of the fusion list ({at: stage}).
std::shared_ptr<const config::ParamSchema> FusionItemKeys();
}  // namespace detail

template <typename Options>
void AddNetworkSpecs(config::OptionsSchema<Options>& s) {
  static_assert(std::is_base_of_v<NetworkConfig, Options>, "Options must derive from nn::NetworkConfig");
  using config::ComponentConfig;
  s.template Add<ComponentConfig>("rgb_backbone", &Options::rgb_backbone)
      .Kind("backbone").Required().Help("image branch, e.g. backbone/resnet34_psp");
  s.template Add<ComponentConfig>("point_backbone", &Options::point_backbone)
      .Kind("backbone").Required().Help("point branch, e.g. backbone/randla");
  s.template Add<std::vector<ComponentConfig>>("fusion", &Options::fusion)
      .Kind("fusion").ItemKeys(detail::FusionItemKeys())
      .Help("fusion blocks, each {at: stage, type, params}, e.g. fusion/dftr at ds3 and up0");
  s.template Add<ComponentConfig>("final_fusion", &Options::final_fusion)
      .Kind("fusion").Required().Help("gathers image features at the points: fusion/densefusion or fusion/concat");
  s.template Add<ComponentConfig>("head", &Options::head)
      .Kind("head").Required().Help("per-point heads, e.g. head/keypoint_offsets");
  s.template Add<int>("image_height", &Options::image_height).Min(8).Unit("px").Help("image rows the network is built for");
  s.template Add<int>("image_width", &Options::image_width).Min(8).Unit("px").Help("image columns the network is built for");
  s.template Add<int>("num_points", &Options::num_points).Min(1).Help("sampled points N (preprocess.num_points must match)");
  s.template Add<int>("num_classes", &Options::num_classes).Min(2).Help("segmentation classes; class c is object id c, 0 = background");
}

}  // namespace posevote::nn
