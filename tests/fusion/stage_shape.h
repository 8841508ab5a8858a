// nn::StageShape from its six fields in one call, for the tests that bind fusion modules directly
// (fusion_test, ffb6d_pvn3d_units_test).
#pragma once

#include <string>

#include "posevote/nn/interfaces.h"

namespace posevote::nn_test {

inline nn::StageShape Stage(const std::string& name, int image_channels, int height, int width, int point_channels,
                            int points) {
  nn::StageShape shape;
  shape.stage = name;
  shape.image_channels = image_channels;
  shape.image_height = height;
  shape.image_width = width;
  shape.point_channels = point_channels;
  shape.num_points = points;
  return shape;
}

}  // namespace posevote::nn_test
