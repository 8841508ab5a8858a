#include "solvers/register.h"

#include "solvers/ceres_refiner.h"
#include "solvers/icp_refiner.h"
#include "solvers/kabsch.h"

namespace posevote::solvers {

namespace cap = plugin::capability;

util::Status RegisterSolverPlugins(plugin::Registry& registry) {
  PV_RETURN_IF_ERROR(registry.Add(plugin::MakePluginInfo<KabschSolver, KabschOptions>(
      "solver/kabsch", "weighted least-squares rigid fit (Kabsch/Umeyama, reflection fixed) to the voted keypoints",
      KabschSchema(), plugin::Capabilities::Of({cap::kKeypoints}, {cap::kPose}))));
  PV_RETURN_IF_ERROR(registry.Add(plugin::MakePluginInfo<CeresRefiner, CeresRefinerOptions>(
      "refiner/ceres", "robust Ceres refinement over SE(3): whitened keypoint residuals, optional point-to-plane",
      CeresRefinerSchema(), plugin::Capabilities::Of({cap::kPose}, {cap::kPose}))));
  PV_RETURN_IF_ERROR(registry.Add(plugin::MakePluginInfo<IcpRefiner, IcpRefinerOptions>(
      "refiner/icp", "PCL ICP (point-to-point or point-to-plane) of the posed model onto the observed points",
      IcpRefinerSchema(), plugin::Capabilities::Of({cap::kPose}, {cap::kPose}))));
  return util::Status::Ok();
}

}  // namespace posevote::solvers
