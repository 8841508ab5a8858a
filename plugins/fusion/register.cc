#include "fusion/register.h"

namespace posevote::fusion {

util::Status RegisterFusionPlugins(plugin::Registry& registry) {
  PV_RETURN_IF_ERROR(registry.Add(DftrPluginInfo()));
  PV_RETURN_IF_ERROR(registry.Add(DenseFusionPluginInfo()));
  PV_RETURN_IF_ERROR(registry.Add(ConcatPluginInfo()));
  PV_RETURN_IF_ERROR(registry.Add(Ffb6dPluginInfo()));
  return util::Status::Ok();
}

}  // namespace posevote::fusion
