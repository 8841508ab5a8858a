// Shared by the render test files (one binary, compiled in unity batches: tests/CMakeLists.txt).
#pragma once

#include <Eigen/Core>

#include "posevote/geometry/types.h"

namespace posevote::render::testing {

// YCB-Video K1 (docs/references.md §4.1).
inline geometry::CameraIntrinsics YcbCamera() { return {1066.778, 1067.487, 312.9869, 241.3109, 640, 480}; }

// The ray (Z = 1) through the point where the rasteriser samples pixel (u, v): (u + 0.5, v + 0.5),
// bop_toolkit's convention.
inline Eigen::Vector3d PixelRay(const geometry::CameraIntrinsics& camera, double u, double v) {
  return {(u + 0.5 - camera.cx) / camera.fx, (v + 0.5 - camera.cy) / camera.fy, 1};
}

}  // namespace posevote::render::testing
