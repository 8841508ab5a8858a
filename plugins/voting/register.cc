#include "voting/register.h"

#include "voting/meanshift.h"
#include "voting/ransac.h"
#include "voting/wvwv.h"

namespace posevote::voting {

namespace cap = plugin::capability;

util::Status RegisterVotingPlugins(plugin::Registry& registry) {
  PV_RETURN_IF_ERROR(registry.Add(plugin::MakePluginInfo<WvwvVoter, WvwvOptions>(
      "voter/wvwv", "weighted vector-wise voting [DFTr]: confidence-weighted least-squares intersection of vote lines",
      WvwvSchema(), plugin::Capabilities::Of({cap::kOffsets}, {cap::kKeypoints, cap::kKeypointCovariance}))));
  PV_RETURN_IF_ERROR(registry.Add(plugin::MakePluginInfo<MeanShiftVoter, MeanShiftOptions>(
      "voter/meanshift", "Gaussian MeanShift on the point votes p - o, blurring [FFB6D] or classic [PVN3D]",
      MeanShiftSchema(), plugin::Capabilities::Of({cap::kOffsets, cap::kOffsetMagnitude}, {cap::kKeypoints}))));
  PV_RETURN_IF_ERROR(registry.Add(plugin::MakePluginInfo<RansacVoter, RansacOptions>(
      "voter/ransac", "RANSAC over pairs of vote lines with a confidence-weighted refit, 3-D [PVNet]",
      RansacSchema(), plugin::Capabilities::Of({cap::kOffsets}, {cap::kKeypoints, cap::kKeypointCovariance}))));
  return util::Status::Ok();
}

}  // namespace posevote::voting
