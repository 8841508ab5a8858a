#include "predictors/register.h"

#include "predictors/oracle.h"
#include "predictors/replay.h"

namespace posevote::predictors {

namespace {
// Both read ground-truth-shaped fields: labels, offsets and confidences always, the center field
// with `center`, true lengths unless `directions_only`.
plugin::Capabilities FieldCapabilities() {
  namespace cap = plugin::capability;
  plugin::Capabilities c = plugin::Capabilities::Of({}, {cap::kLabels, cap::kOffsets, cap::kConfidence});
  c.ProvidesIf("center", "true", {cap::kCenter}).ProvidesUnless("directions_only", "true", {cap::kOffsetMagnitude});
  return c;
}
}  // namespace

util::Status RegisterPredictorPlugins(plugin::Registry& registry) {
  PV_RETURN_IF_ERROR(registry.Add(plugin::MakePluginInfo<OraclePredictor>(
      "predictor/oracle",
      "fields a perfect network would predict, from ground truth, degraded by a seeded noise model",
      OraclePredictor::Schema(), FieldCapabilities())));
  return registry.Add(plugin::MakePluginInfo<ReplayPredictor>(
      "predictor/replay", "fields a network already produced, read per frame from an .npz numpy wrote",
      ReplayPredictor::Schema(), FieldCapabilities()));
}
}  // namespace posevote::predictors
