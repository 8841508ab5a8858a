#include "backbones/register.h"

namespace posevote::backbones {

util::Status RegisterBackbonePlugins(plugin::Registry& registry) {
  PV_RETURN_IF_ERROR(registry.Add(ResNet34PspInfo()));
  PV_RETURN_IF_ERROR(registry.Add(RandlaInfo()));
  PV_RETURN_IF_ERROR(registry.Add(PointNet2Info()));
  return util::Status::Ok();
}

}  // namespace posevote::backbones
