#include "posevote/nn/interfaces.h"

#include <new>
#include <sstream>

#include <c10/util/Exception.h>

namespace posevote::nn {

std::string TensorText(const at::Tensor& t) {
  if (!t.defined()) return "undefined";
  std::ostringstream os;
  os << t.sizes() << " " << t.scalar_type();
  return os.str();
}

util::Status PluginCallError(const plugin::Plugin& plugin, std::string_view kind, std::string_view stage,
                             const std::exception& error) {
  std::string message = plugin.key().empty() ? std::string(kind) + " plugin" : plugin.key();
  message += " at stage '";
  message += stage;
  message += "': ";
  // c10::Error's what() appends a C++ backtrace of the throw site: useless to a user, so left out.
  const auto* torch_error = dynamic_cast<const c10::Error*>(&error);
  message += torch_error != nullptr ? "torch error: " : "error: ";
  message += torch_error != nullptr ? torch_error->what_without_backtrace() : error.what();
  const bool out_of_memory = dynamic_cast<const c10::OutOfMemoryError*>(&error) != nullptr ||
                             dynamic_cast<const std::bad_alloc*>(&error) != nullptr;
  return {out_of_memory ? util::StatusCode::kResourceExhausted : util::StatusCode::kInternal, std::move(message)};
}

// Key functions: vtables and typeinfo live in libposevote_nn only.
LearnedPlugin::~LearnedPlugin() = default;
FeatureExtractor::~FeatureExtractor() = default;
util::Status FeatureExtractor::CheckInput(const NetworkInput& /*input*/) const { return util::Status::Ok(); }

util::Status FeatureExtractor::Bind(int image_height, int image_width, int num_points) {
  return GuardPluginCall(*this, kKind, "bind", [&] { return BindImpl(image_height, image_width, num_points); });
}

util::Result<FeatureExtractor::State> FeatureExtractor::Begin(const NetworkInput& input) {
  return GuardPluginCall(*this, kKind, "begin", [&]() -> util::Result<State> {
    PV_RETURN_IF_ERROR(CheckInput(input));
    return BeginImpl(input);
  });
}

util::Status FeatureExtractor::RunStage(const std::string& stage, const NetworkInput& input, State& state) {
  return GuardPluginCall(*this, kKind, stage, [&] { return RunStageImpl(stage, input, state); });
}

FusionBlock::~FusionBlock() = default;

util::Result<StageShape> FusionBlock::Bind(const StageShape& input) {
  stage_ = input.stage;
  return GuardPluginCall(*this, kKind, stage_, [&] { return BindImpl(input); });
}

util::Result<std::pair<at::Tensor, at::Tensor>> FusionBlock::Fuse(const at::Tensor& image_features,
                                                                  const at::Tensor& point_features,
                                                                  const NetworkInput& input) {
  return GuardPluginCall(*this, kKind, stage_, [&] { return FuseImpl(image_features, point_features, input); });
}

VectorFieldHead::~VectorFieldHead() = default;

util::Status VectorFieldHead::Bind(int in_channels, int num_classes) {
  return GuardPluginCall(*this, kKind, "bind", [&] { return BindImpl(in_channels, num_classes); });
}

util::Result<VectorFieldHead::Output> VectorFieldHead::Forward(const at::Tensor& fused_features) {
  return GuardPluginCall(*this, kKind, "head", [&] { return ForwardImpl(fused_features); });
}
}  // namespace posevote::nn
