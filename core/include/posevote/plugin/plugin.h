// Plugin: the base of every object a plugin factory creates, and the capability words used
// to check at composition time that one stage can feed the next.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace posevote::plugin {

// Capability words. A stage lists what it provides to the next stage and what it requires
// from the one before; Pipeline::Compose checks requires ⊆ provides and names both stages.
namespace capability {
inline constexpr std::string_view kLabels = "labels";                     // per-point class labels
inline constexpr std::string_view kOffsets = "offsets";                   // per-point keypoint offsets (directions at least)
inline constexpr std::string_view kOffsetMagnitude = "offset_magnitude";  // offsets carry true length (metres)
inline constexpr std::string_view kConfidence = "confidence";             // per-point per-keypoint confidence
inline constexpr std::string_view kCenter = "center";                     // a center offset field besides the K keypoints
inline constexpr std::string_view kKeypoints = "keypoints";               // voted keypoints
inline constexpr std::string_view kKeypointCovariance = "keypoint_covariance";  // per-keypoint 3x3 covariance
inline constexpr std::string_view kPose = "pose";                         // a rigid pose
}  // namespace capability

// Base class of all plugin objects (voters, solvers, predictors, ...). Each kind's interface
// derives from it and declares `static constexpr std::string_view kKind`.
class Plugin {
 public:
  virtual ~Plugin();
  // The registry key it was created under ("voter/wvwv"); set by the registry.
  const std::string& key() const { return key_; }
  // Capabilities of this configured instance (they may depend on its params).
  virtual std::vector<std::string> Provides() const { return {}; }
  virtual std::vector<std::string> Requires() const { return {}; }

 private:
  friend class Registry;
  std::string key_;
};

}  // namespace posevote::plugin
