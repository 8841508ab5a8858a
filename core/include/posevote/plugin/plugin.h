// Plugin: the base of every object a plugin factory creates, and the capability words used
// to check at composition time that one stage can feed the next.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "posevote/config/node.h"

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
// Required of the preprocess by a block nested in a stage (FFB6D's fusion): the point↔pixel
// fusion indices, built when preprocess.pyramid.fusion_indices is true.
inline constexpr std::string_view kFusionIndices = "fusion_indices";
}  // namespace capability

// A stage plugin's capabilities as data (PluginInfo::capabilities): what every instance provides
// and requires, and what it adds when a param of its resolved params has a value (or has not).
// Written into the plugin's manifest (plugin/manifest.h), so that a pipeline's stages are checked
// against each other without opening a library (pipeline::CheckStages); when a library is opened,
// Pipeline::Compose checks that each instance's Provides()/Requires() agree with it.
struct CapabilityRule {
  // Dotted path into the resolved params ("center", "head.params.confidence", "fusion.type");
  // through a list the path goes on in every element.
  std::string param;
  // The value compared with the scalars found at `param`: as booleans when both read as YAML
  // booleans (true, True, yes, ...), as text otherwise.
  std::string value;
  // false: the rule applies when some scalar at `param` equals `value`; true: when none does
  // (an absent param included).
  bool negate = false;
  std::vector<std::string> provides;
  std::vector<std::string> requires_;
};

struct Capabilities {
  // false for a plugin that declares none (a non-stage plugin, or a manifest written before
  // capabilities were recorded): nothing can be checked from it.
  bool declared = false;
  std::vector<std::string> provides;
  std::vector<std::string> requires_;
  std::vector<CapabilityRule> rules;

  // A declaration with these fixed words (declared = true).
  static Capabilities Of(std::initializer_list<std::string_view> requires_words,
                         std::initializer_list<std::string_view> provides_words);
  // Adds a rule: provides `words` when `param` is (ProvidesIf) or is not (ProvidesUnless)
  // `value`; RequiresIf likewise for requirements.
  Capabilities& ProvidesIf(std::string param, std::string value, std::initializer_list<std::string_view> words);
  Capabilities& ProvidesUnless(std::string param, std::string value, std::initializer_list<std::string_view> words);
  Capabilities& RequiresIf(std::string param, std::string value, std::initializer_list<std::string_view> words);

  // What an instance configured with `resolved_params` provides and requires: the fixed words,
  // then each applying rule's, in order, without repeats.
  std::vector<std::string> ProvidesFor(const config::ConfigNode& resolved_params) const;
  std::vector<std::string> RequiresFor(const config::ConfigNode& resolved_params) const;
  // Whether `rule` applies to `resolved_params`.
  static bool Applies(const CapabilityRule& rule, const config::ConfigNode& resolved_params);

 private:
  std::vector<std::string> WordsFor(const config::ConfigNode& resolved_params, std::vector<std::string> Capabilities::*fixed,
                                    std::vector<std::string> CapabilityRule::*added) const;
};

// Base class of all plugin objects (voters, solvers, predictors, ...). Each kind's interface
// derives from it and declares `static constexpr std::string_view kKind`.
class Plugin {
 public:
  virtual ~Plugin();
  // The registry key it was created under ("voter/wvwv"); set by the registry.
  const std::string& key() const { return key_; }
  // Capabilities of this configured instance (they may depend on its params). By default what its
  // PluginInfo::capabilities declare for its params (set by the registry); an override must agree
  // with the declaration (Pipeline::Compose refuses a stage whose instance differs from it).
  virtual std::vector<std::string> Provides() const { return declared_provides_; }
  virtual std::vector<std::string> Requires() const { return declared_requires_; }

 private:
  friend class Registry;
  std::string key_;
  std::vector<std::string> declared_provides_;
  std::vector<std::string> declared_requires_;
};

}  // namespace posevote::plugin
