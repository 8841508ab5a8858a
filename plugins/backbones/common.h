// Helpers shared by the two backbones (torch-free).
#pragma once

#include <cmath>
#include <sstream>
#include <string>

#include "posevote/config/schema.h"

namespace posevote::backbones {

// The `width` param both backbones declare (the Options field `member`, default 1).
template <typename Options>
void AddWidthParam(config::OptionsSchema<Options>& schema, double Options::*member) {
  schema.Add("width", member)
      .Range(1e-3, 16)
      .Help("channel multiplier: every layer has round(width x the reference's channels)");
}

// The `color_scale` param both backbones declare: the factor the cloud's colour rows (3–5, 0–255
// as the references feed them) are multiplied by before the first layer. 1 (the default) is the
// references' input; 1/255 puts the colours on the scale of the coordinates (m) and the unit
// normals, so that the first layer's mix is not 40–220× dominated by colour (docs/training.md,
// "What limits learning": the point branch's inputs).
template <typename Options>
void AddColorScaleParam(config::OptionsSchema<Options>& schema, double Options::*member) {
  schema.Add("color_scale", member)
      .Range(1e-6, 1)
      .Help("factor on the cloud's rgb rows (0-255) before the first layer; 1 = the reference, 1/255 = unit scale");
}

// The channel count `base` of the reference network scaled by the `width` multiplier, rounded to
// the nearest integer (width 1 gives the reference's channels exactly). May be 0 for a tiny
// width: Bind refuses that with ChannelError.
inline int ScaledChannels(int base, double width) { return static_cast<int>(std::lround(base * width)); }

// The message for a width that makes a layer narrower than `minimum` channels.
inline std::string ChannelError(const std::string& key, double width, const std::string& layer, int base, int minimum) {
  std::ostringstream os;
  os << key << ": width " << width << " makes " << layer << " " << ScaledChannels(base, width) << " channels wide ("
     << base << " at width 1), at least " << minimum << " needed";
  return os.str();
}

}  // namespace posevote::backbones
