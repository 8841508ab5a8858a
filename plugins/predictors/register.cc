#include "predictors/register.h"

#include "predictors/oracle.h"

namespace posevote::predictors {
util::Status RegisterPredictorPlugins(plugin::Registry& registry) {
  return registry.Add(plugin::MakePluginInfo<OraclePredictor>(
      "predictor/oracle",
      "fields a perfect network would predict, from ground truth, degraded by a seeded noise model",
      OraclePredictor::Schema()));
}
}  // namespace posevote::predictors
