#include "posevote/nn/interfaces.h"

#include <sstream>

namespace posevote::nn {

std::string TensorText(const at::Tensor& t) {
  if (!t.defined()) return "undefined";
  std::ostringstream os;
  os << t.sizes() << " " << t.scalar_type();
  return os.str();
}

// Key functions: vtables and typeinfo live in libposevote_nn only.
LearnedPlugin::~LearnedPlugin() = default;
FeatureExtractor::~FeatureExtractor() = default;
util::Status FeatureExtractor::CheckInput(const NetworkInput& /*input*/) const { return util::Status::Ok(); }
FusionBlock::~FusionBlock() = default;
VectorFieldHead::~VectorFieldHead() = default;
}  // namespace posevote::nn
