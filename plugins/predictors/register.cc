#include "predictors/register.h"

#include "predictors/oracle.h"
#include "predictors/replay.h"

namespace posevote::predictors {
util::Status RegisterPredictorPlugins(plugin::Registry& registry) {
  PV_RETURN_IF_ERROR(registry.Add(plugin::MakePluginInfo<OraclePredictor>(
      "predictor/oracle",
      "fields a perfect network would predict, from ground truth, degraded by a seeded noise model",
      OraclePredictor::Schema())));
  return registry.Add(plugin::MakePluginInfo<ReplayPredictor>(
      "predictor/replay", "fields a network already produced, read per frame from an .npz numpy wrote",
      ReplayPredictor::Schema()));
}
}  // namespace posevote::predictors
