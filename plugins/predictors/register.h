// Registration of the torch-free predictor plugins (predictor/oracle, predictor/replay).
#pragma once

#include "posevote/plugin/registry.h"
#include "posevote/util/status.h"

namespace posevote::predictors {
util::Status RegisterPredictorPlugins(plugin::Registry& registry);
}  // namespace posevote::predictors
