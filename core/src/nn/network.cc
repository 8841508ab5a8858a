// nn::Network: composition, the stage loop and the module tree (see network.h). Checkpoints and
// the reference import are in weights.cc.
#include "posevote/nn/network.h"

#include <ATen/record_function.h>
#include <torch/torch.h>

#include <sstream>
#include <utility>

#include "posevote/config/node.h"
#include "posevote/config/schema.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/check.h"
#include "posevote/util/strings.h"
#include "posevote/util/timer.h"

namespace posevote::nn {

namespace {

const std::vector<std::string>& KnownStages() {
  static const std::vector<std::string> stages = {"ds0", "ds1", "ds2", "ds3", "up0", "up1", "up2", "up3"};
  return stages;
}

std::string ImageShape(const StageShape& s) {
  return std::to_string(s.image_channels) + "×" + std::to_string(s.image_height) + "×" + std::to_string(s.image_width);
}
std::string PointShape(const StageShape& s) {
  return std::to_string(s.point_channels) + "×" + std::to_string(s.num_points);
}
std::string Describe(const std::string& role, const config::ComponentConfig& c) { return role + " (" + c.type + ")"; }

template <typename Interface>
util::Result<std::unique_ptr<Interface>> CreateComponent(const plugin::Registry& registry, const std::string& role,
                                                         const config::ComponentConfig& c) {
  if (c.type.empty()) return util::InvalidArgument(role + ": no component configured");
  auto created = registry.Create<Interface>(c.type, c.params.is_null() ? config::ConfigNode::Map() : c.params);
  if (!created.ok()) return util::Status(created.status().code(), role + ": " + created.status().message());
  return std::move(created).value();
}

std::string FusionStageName(const config::ComponentConfig& c) {
  if (c.extra.is_map()) {
    if (const config::ConfigNode* at = c.extra.Find("at"); at != nullptr && at->is_scalar()) return at->scalar();
  }
  return "";
}

std::string StageNames(const std::vector<StageShape>& stages) {
  std::vector<std::string> names;
  for (const StageShape& s : stages) names.push_back(s.stage);
  return util::Join(names, ",");
}

}  // namespace

namespace detail {
std::shared_ptr<const config::ParamSchema> FusionItemKeys() {
  struct Keys {
    std::string at;
  };
  static const std::shared_ptr<const config::ParamSchema> schema = [] {
    config::OptionsSchema<Keys> s;
    s.Add("at", &Keys::at).Choices(KnownStages()).Required().Help("stage the block sits after (both branches)");
    return s.shared_schema();
  }();
  return schema;
}
}  // namespace detail

std::string NetworkConfigText(const NetworkConfig& c) {
  config::ConfigNode map = config::ConfigNode::Map();
  map.Set("rgb_backbone", config::detail::ToNode(c.rgb_backbone));
  map.Set("point_backbone", config::detail::ToNode(c.point_backbone));
  map.Set("fusion", config::detail::ToNode(c.fusion));
  map.Set("final_fusion", config::detail::ToNode(c.final_fusion));
  map.Set("head", config::detail::ToNode(c.head));
  map.Set("image_height", config::detail::ToNode(c.image_height));
  map.Set("image_width", config::detail::ToNode(c.image_width));
  map.Set("num_points", config::detail::ToNode(c.num_points));
  map.Set("num_classes", config::detail::ToNode(c.num_classes));
  return config::EmitYaml(map);
}

util::Result<NetworkConfig> NetworkConfigFromParams(const config::ConfigNode& p) {
  if (!p.is_map()) return util::InvalidArgument("network params: not a map");
  NetworkConfig c;
  auto component = [&](const char* key, config::ComponentConfig& out) -> util::Status {
    const config::ConfigNode* n = p.Find(key);
    if (n == nullptr || !n->is_map() || n->Find("type") == nullptr) {
      return util::InvalidArgument(std::string("network params: '") + key + "' is missing or not a {type, params} component");
    }
    config::detail::FromNode(*n, out);
    return util::Status();
  };
  for (auto [key, member] : {std::pair{"rgb_backbone", &NetworkConfig::rgb_backbone},
                             std::pair{"point_backbone", &NetworkConfig::point_backbone},
                             std::pair{"final_fusion", &NetworkConfig::final_fusion},
                             std::pair{"head", &NetworkConfig::head}}) {
    if (util::Status s = component(key, c.*member); !s.ok()) return s;
  }
  if (const config::ConfigNode* f = p.Find("fusion"); f != nullptr && !f->is_null()) {
    if (!f->is_sequence()) return util::InvalidArgument("network params: 'fusion' is not a list");
    config::detail::FromNode(*f, c.fusion);
  }
  for (auto [key, member] : {std::pair{"image_height", &NetworkConfig::image_height},
                             std::pair{"image_width", &NetworkConfig::image_width},
                             std::pair{"num_points", &NetworkConfig::num_points},
                             std::pair{"num_classes", &NetworkConfig::num_classes}}) {
    const config::ConfigNode* n = p.Find(key);
    if (n == nullptr || n->is_null()) continue;  // keep the default
    if (!n->AsInt()) return util::InvalidArgument(std::string("network params: '") + key + "' is not an int");
    c.*member = static_cast<int>(*n->AsInt());
  }
  return c;
}

Network::~Network() = default;

std::string Network::ConfigTextAs(const std::string& checkpoint_text) const {
  util::Diagnostics diagnostics;
  auto node = config::ParseYamlString(checkpoint_text, "checkpoint", diagnostics);
  if (!node || !node->is_map()) return config_text_;
  auto theirs = NetworkConfigFromParams(*node);
  if (!theirs.ok() || theirs->fusion.size() != config_.fusion.size()) return config_text_;
  NetworkConfig ours = config_;
  auto drop_defaults = [&](config::ComponentConfig& mine, const config::ComponentConfig& recorded) {
    if (mine.type != recorded.type || !mine.params.is_map() || !recorded.params.is_map()) return;
    auto it = param_defaults_.find(mine.type);
    if (it == param_defaults_.end()) return;
    std::vector<std::string> drop;
    for (const auto& e : mine.params.entries()) {
      auto d = it->second.find(e.key);
      if (recorded.params.Find(e.key) == nullptr && d != it->second.end() &&
          config::EmitYamlInline(d->second) == config::EmitYamlInline(e.value)) {
        drop.push_back(e.key);
      }
    }
    for (const std::string& key : drop) mine.params.Erase(key);
  };
  drop_defaults(ours.rgb_backbone, theirs->rgb_backbone);
  drop_defaults(ours.point_backbone, theirs->point_backbone);
  drop_defaults(ours.final_fusion, theirs->final_fusion);
  drop_defaults(ours.head, theirs->head);
  for (std::size_t i = 0; i < ours.fusion.size(); ++i) drop_defaults(ours.fusion[i], theirs->fusion[i]);
  return NetworkConfigText(ours);
}

util::Result<std::unique_ptr<Network>> Network::Create(const NetworkConfig& config, const plugin::Registry& registry,
                                                       std::uint64_t seed) {
  std::unique_ptr<Network> net(new Network());
  net->config_ = config;
  net->config_text_ = NetworkConfigText(config);
  std::vector<const config::ComponentConfig*> components = {&config.rgb_backbone, &config.point_backbone,
                                                            &config.final_fusion, &config.head};
  for (const config::ComponentConfig& f : config.fusion) components.push_back(&f);
  for (const config::ComponentConfig* c : components) {
    const plugin::PluginInfo* info = registry.Find(c->type);
    if (info == nullptr) continue;  // CreateComponent below reports it
    auto& defaults = net->param_defaults_[c->type];
    for (const config::ParamSpec& spec : info->schema->specs()) {
      if (!spec.default_value.is_null()) defaults[spec.name] = spec.default_value;
    }
  }
  if (config.image_height <= 0 || config.image_width <= 0 || config.num_points <= 0 || config.num_classes < 2) {
    return util::InvalidArgument("network: image size, num_points and num_classes must be positive (num_classes >= 2), got " +
                                 std::to_string(config.image_height) + "×" + std::to_string(config.image_width) + ", " +
                                 std::to_string(config.num_points) + ", " + std::to_string(config.num_classes));
  }
  torch::manual_seed(seed);

  // Backbones.
  auto rgb = CreateComponent<FeatureExtractor>(registry, "rgb_backbone", config.rgb_backbone);
  if (!rgb.ok()) return rgb.status();
  net->rgb_ = std::move(rgb).value();
  auto point = CreateComponent<FeatureExtractor>(registry, "point_backbone", config.point_backbone);
  if (!point.ok()) return point.status();
  net->point_ = std::move(point).value();
  const std::string rgb_name = Describe("rgb_backbone", config.rgb_backbone);
  const std::string point_name = Describe("point_backbone", config.point_backbone);
  if (!net->rgb_->is_image()) return util::InvalidArgument(rgb_name + " is a point backbone; rgb_backbone needs an image backbone");
  if (net->point_->is_image()) return util::InvalidArgument(point_name + " is an image backbone; point_backbone needs a point backbone");
  if (util::Status s = net->rgb_->Bind(config.image_height, config.image_width, config.num_points); !s.ok()) {
    return util::Status(s.code(), rgb_name + ": " + s.message());
  }
  if (util::Status s = net->point_->Bind(config.image_height, config.image_width, config.num_points); !s.ok()) {
    return util::Status(s.code(), point_name + ": " + s.message());
  }
  const std::vector<StageShape> rgb_stages = net->rgb_->Stages();
  const std::vector<StageShape> point_stages = net->point_->Stages();
  if (rgb_stages.empty() || point_stages.empty()) {
    return util::InvalidArgument((rgb_stages.empty() ? rgb_name : point_name) + " has no stages");
  }
  if (StageNames(rgb_stages) != StageNames(point_stages)) {
    return util::InvalidArgument("the backbones' stages differ: " + rgb_name + " has " + StageNames(rgb_stages) +
                                 ", " + point_name + " has " + StageNames(point_stages));
  }
  for (std::size_t i = 0; i < rgb_stages.size(); ++i) {
    StageShapes s;
    s.stage = rgb_stages[i].stage;
    s.rgb = rgb_stages[i];
    s.point = point_stages[i];
    net->stages_.push_back(std::move(s));
  }

  // Fusion blocks, in stage order.
  std::vector<std::pair<std::size_t, std::size_t>> order;  // (stage index, fusion index)
  for (std::size_t f = 0; f < config.fusion.size(); ++f) {
    const config::ComponentConfig& c = config.fusion[f];
    const std::string name = "fusion[" + std::to_string(f) + "] (" + c.type + ")";
    const std::string at = FusionStageName(c);
    std::size_t stage_index = net->stages_.size();
    for (std::size_t i = 0; i < net->stages_.size(); ++i) {
      if (net->stages_[i].stage == at) stage_index = i;
    }
    if (stage_index == net->stages_.size()) {
      return util::InvalidArgument(name + " is at stage '" + at + "', which " + rgb_name + " and " + point_name +
                                   " do not both have (their stages: " + StageNames(rgb_stages) + ")");
    }
    if (!net->stages_[stage_index].fusion_key.empty()) {
      return util::InvalidArgument(name + " is at stage '" + at + "', which already has a fusion block (" +
                                   net->stages_[stage_index].fusion_key + ")");
    }
    net->stages_[stage_index].fusion_key = c.type;
    order.emplace_back(stage_index, f);
  }
  std::sort(order.begin(), order.end());
  for (const auto& [stage_index, f] : order) {
    const config::ComponentConfig& c = config.fusion[f];
    const StageShapes& st = net->stages_[stage_index];
    const std::string name = "fusion[" + std::to_string(f) + "] (" + c.type + " at " + st.stage + ")";
    const std::string gives = "rgb_backbone " + st.stage + " gives " + ImageShape(st.rgb) + " (" +
                              std::to_string(st.rgb.image_height * st.rgb.image_width) + " tokens), point_backbone " +
                              st.stage + " gives " + PointShape(st.point) + " (" +
                              std::to_string(st.point.num_points) + " tokens)";
    auto block = CreateComponent<FusionBlock>(registry, "fusion[" + std::to_string(f) + "]", c);
    if (!block.ok()) return block.status();
    StageShape in;
    in.stage = st.stage;
    in.image_channels = st.rgb.image_channels;
    in.image_height = st.rgb.image_height;
    in.image_width = st.rgb.image_width;
    in.point_channels = st.point.point_channels;
    in.num_points = st.point.num_points;
    auto out = (*block)->Bind(in);
    if (!out.ok()) return util::Status(out.status().code(), name + ": " + out.status().message() + "; " + gives);
    if (out->image_channels != in.image_channels || out->image_height != in.image_height ||
        out->image_width != in.image_width || out->point_channels != in.point_channels ||
        out->num_points != in.num_points) {
      return util::InvalidArgument(name + " changes the stage's shapes to image " + ImageShape(*out) + " and points " +
                                   PointShape(*out) + "; " + gives + " and the next stages expect those");
    }
    net->fusion_.push_back({st.stage, std::move(block).value()});
  }

  // Final fusion and head.
  {
    const StageShapes& last = net->stages_.back();
    auto final_block = CreateComponent<FusionBlock>(registry, "final_fusion", config.final_fusion);
    if (!final_block.ok()) return final_block.status();
    net->final_ = std::move(final_block).value();
    StageShape in;
    in.stage = "final";
    in.image_channels = last.rgb.image_channels;
    in.image_height = last.rgb.image_height;
    in.image_width = last.rgb.image_width;
    in.point_channels = last.point.point_channels;
    in.num_points = last.point.num_points;
    auto out = net->final_->Bind(in);
    const std::string name = Describe("final_fusion", config.final_fusion);
    if (!out.ok()) {
      return util::Status(out.status().code(), name + ": " + out.status().message() + "; rgb_backbone " + last.stage +
                                                   " gives " + ImageShape(last.rgb) + ", point_backbone " + last.stage +
                                                   " gives " + PointShape(last.point));
    }
    if (out->point_channels <= 0) return util::Internal(name + " reports no output channels");
    auto head = CreateComponent<VectorFieldHead>(registry, "head", config.head);
    if (!head.ok()) return head.status();
    net->head_ = std::move(head).value();
    if (util::Status s = net->head_->Bind(out->point_channels, config.num_classes); !s.ok()) {
      return util::Status(s.code(), Describe("head", config.head) + ": " + s.message() + "; " + name + " gives " +
                                        std::to_string(out->point_channels) + " channels per point");
    }
  }

  // The module tree, named by role.
  net->root_ = std::make_shared<torch::nn::Module>("Network");
  net->root_->register_module("rgb_backbone", net->rgb_->module());
  net->root_->register_module("point_backbone", net->point_->module());
  auto fusion_root = std::make_shared<torch::nn::Module>("Fusion");
  for (const FusionAt& f : net->fusion_) fusion_root->register_module(f.stage, f.block->module());
  net->root_->register_module("fusion", fusion_root);
  net->root_->register_module("final_fusion", net->final_->module());
  net->root_->register_module("head", net->head_->module());
  return net;
}

util::Result<VectorFieldHead::Output> Network::Forward(const NetworkInput& input) {
  if (!input.rgb.defined() || input.rgb.dim() != 4 || input.rgb.size(2) != config_.image_height ||
      input.rgb.size(3) != config_.image_width) {
    return util::InvalidArgument("network: built for B×3×" + std::to_string(config_.image_height) + "×" +
                                 std::to_string(config_.image_width) + " images, the input rgb is " +
                                 TensorText(input.rgb));
  }
  if (!input.cloud.defined() || input.cloud.dim() != 3 || input.cloud.size(2) != config_.num_points) {
    return util::InvalidArgument("network: built for B×9×" + std::to_string(config_.num_points) +
                                 " clouds, the input cloud is " + TensorText(input.cloud));
  }
  const bool cuda = input.rgb.is_cuda();
  util::Stopwatch clock;
  auto lap = [&](const std::string& stage) {
    if (!timing_hook_) return;
    if (cuda) torch::cuda::synchronize();
    timing_hook_(stage, clock.ElapsedMs());
    clock.Restart();
  };
  // Each part runs inside a profiler range "<stage>.<role>" (begin.rgb, ds3.fusion, head, …),
  // which a torch profiler records (network_benchmark's POSEVOTE_TORCH_PROFILE) and costs nothing
  // otherwise.
  FeatureExtractor::State rgb_state, point_state;
  {
    RECORD_USER_SCOPE("begin.rgb");
    util::Result<FeatureExtractor::State> begun = rgb_->Begin(input);
    if (!begun.ok()) return begun.status();
    rgb_state = std::move(begun).value();
  }
  {
    RECORD_USER_SCOPE("begin.point");
    util::Result<FeatureExtractor::State> begun = point_->Begin(input);
    if (!begun.ok()) return begun.status();
    point_state = std::move(begun).value();
  }
  lap("begin");
  std::size_t next_fusion = 0;
  for (const StageShapes& stage : stages_) {
    {
      RECORD_USER_SCOPE(stage.stage + ".rgb");
      PV_RETURN_IF_ERROR(rgb_->RunStage(stage.stage, input, rgb_state));
    }
    {
      RECORD_USER_SCOPE(stage.stage + ".point");
      PV_RETURN_IF_ERROR(point_->RunStage(stage.stage, input, point_state));
    }
    if (next_fusion < fusion_.size() && fusion_[next_fusion].stage == stage.stage) {
      RECORD_USER_SCOPE(stage.stage + ".fusion");
      auto fused = fusion_[next_fusion].block->Fuse(rgb_state.features, point_state.features, input);
      if (!fused.ok()) return fused.status();
      rgb_state.features = std::move(fused->first);
      point_state.features = std::move(fused->second);
      ++next_fusion;
    }
    lap(stage.stage);
  }
  at::Tensor fused;
  {
    RECORD_USER_SCOPE("final_fusion");
    auto final_fused = final_->Fuse(rgb_state.features, point_state.features, input);
    if (!final_fused.ok()) return final_fused.status();
    fused = std::move(final_fused->second);
  }
  lap("final_fusion");
  util::Result<VectorFieldHead::Output> out = [&] {
    RECORD_USER_SCOPE("head");
    return head_->Forward(fused);
  }();
  if (!out.ok()) return out.status();
  lap("head");
  return out;
}

std::shared_ptr<torch::nn::Module> Network::module() const { return root_; }
void Network::train(bool on) { root_->train(on); }
bool Network::is_training() const { return root_->is_training(); }
void Network::to(const at::Device& device) { root_->to(device); }
int Network::num_keypoints() const { return head_->num_keypoints(); }
void Network::set_timing_hook(StageTimingHook hook) { timing_hook_ = std::move(hook); }

std::int64_t Network::num_parameters() const {
  std::int64_t n = 0;
  for (const at::Tensor& p : root_->parameters()) n += p.numel();
  return n;
}

std::map<std::string, at::Tensor> Network::NamedTensors() const {
  std::map<std::string, at::Tensor> out;
  for (const auto& p : root_->named_parameters()) out[p.key()] = p.value();
  for (const auto& b : root_->named_buffers()) out[b.key()] = b.value();
  return out;
}

}  // namespace posevote::nn
