// A z-buffer triangle rasteriser on the CPU: depth, object-id labels and a flat-shaded RGB image
// of triangle meshes seen by a pinhole camera. It is the renderer behind synthetic scenes and
// behind the model renderings VSD needs (docs/references.md §8.2, "A renderer is mandatory").
//
// Conventions:
//   - Mesh vertices are in the object frame (metres) and posed by cam_from_obj, so
//     x_cam = cam_from_obj * x_obj; the camera is OpenCV's (z forward, y down).
//   - Projection is the pinhole u = fx·X/Z + cx, v = fy·Y/Z + cy in continuous image
//     coordinates, and pixel (col, row) is sampled at (col + 0.5, row + 0.5): bop_toolkit's
//     convention (its renderers put pixel centres there), so the ray of pixel (col, row) is
//     K⁻¹·(col + 0.5, row + 0.5, 1). A pixel is covered when that point is inside the projected
//     triangle. NOTE: geometry/depth.h back-projects with the reference code's convention (pixel
//     (col, row) ↔ (col, row), no half pixel, docs/references.md §6 item 3). A rendered depth pixel therefore
//     back-projects half a pixel off the surface point it shows: 0.5·Z/f in x and y, about
//     0.47 mm at Z = 1 m with YCB-Video's f ≈ 1067 px. That mismatch is real (it is the one
//     between the reference data loaders and a BOP-convention renderer) and is kept.
//   - Coverage uses edge functions with the top-left fill rule: a centre exactly on a shared edge
//     belongs to exactly one of the two triangles, so closed meshes render without cracks or
//     double writes. Edge functions are evaluated from the two edge end points in a canonical
//     order, which makes the values of two triangles sharing an edge exact negatives.
//   - Depth is perspective-correct: 1/Z is interpolated linearly in screen space (exact for a
//     planar triangle), evaluated in double and stored as float. The depth image holds Z (the
//     camera-frame z coordinate, metres), not the distance along the ray.
//   - Near plane: triangles are clipped against Z = near_m (Sutherland–Hodgman, one plane), so
//     geometry behind or at the camera never projects; a triangle wholly in front of the plane
//     is untouched, one wholly behind it is dropped. There is no far plane.
//   - Occlusion: the nearest surface wins (strict <: on an exact tie the first drawn stays).
//     Several objects can be drawn into the same buffers; each Draw() call tests against what is
//     already there.
//   - Colour (RGB only): the surface colour at a pixel is, by MeshAppearance, a constant, the
//     vertex colours interpolated with perspective-correct barycentric weights, or a texture
//     sampled bilinearly (wrapping) at the perspective-correct texture coordinates (u to the
//     right, v up, as PLY/OpenGL texture coordinates are: texel x = u·W − 0.5, y = (1 − v)·H − 0.5).
//     Shading is flat, per face, two-sided: colour × (ambient + (1 − ambient)·max(0, n·l)), n the
//     face normal turned toward the camera, l a fixed unit direction toward the light in the
//     camera frame. Deterministic: the same inputs give bit-identical images.
//   - Threads: Draw() splits the image rows into bands handed to `num_threads` threads (the
//     caller included); every band walks all triangles in mesh order, so each pixel sees the
//     same sequence of depth tests whatever the thread count: the images are bit-identical for
//     any num_threads.
// Buffers (all camera.height × camera.width): depth CV_32FC1 (metres, 0 = empty), labels
// CV_32SC1 (0 = nothing drawn there or drawn with label 0), rgb CV_8UC3 (R, G, B order).
//
// Thread-safety: a Rasterizer is not safe to use from several threads at once (its own worker
// threads are internal to Draw); separate instances are independent. Complexity of Draw():
// O(V + F·bands + Σ_f pixels in the clipped bounding box of face f), spread over num_threads.
#pragma once

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "posevote/geometry/mesh.h"
#include "posevote/geometry/types.h"
#include "posevote/io/ply.h"
#include "posevote/util/status.h"

namespace posevote::render {

struct RasterizerOptions {
  // Near clipping plane (metres, > 0).
  double near_m = 0.01;
  // Skip faces whose outward normal points away from the camera. Only correct for closed meshes
  // with outward winding; off by default, so open meshes (planes) render from both sides.
  bool cull_back_faces = false;
  // Direction toward the light, camera frame (normalised on use): above-left of the camera,
  // shining along +z.
  Eigen::Vector3d light_direction{-0.3, -0.5, -1.0};
  // Fraction of the base colour a face gets when it is not lit at all, in [0, 1].
  double ambient = 0.3;
  // RGB of empty pixels.
  cv::Vec3b background_rgb{0, 0, 0};
  // Threads Draw() uses (≥ 1; the caller counts as one). The output does not depend on it.
  int num_threads = 1;
};

// How a mesh is coloured. The first that applies: a texture (texcoords with V rows and a
// non-empty texture), vertex colours (V rows), else base_rgb everywhere.
struct MeshAppearance {
  cv::Vec3b base_rgb{255, 255, 255};
  io::MeshColors vertex_colors;  // V × 3 RGB, or empty
  io::MeshTexcoords texcoords;   // V × 2 (u, v), or empty
  cv::Mat texture;               // CV_8UC3 RGB, or empty
};

class Rasterizer {
 public:
  // Errors: kInvalidArgument for a non-positive image size or focal length, near_m ≤ 0, ambient
  // outside [0, 1], a zero light direction or num_threads < 1.
  static util::Result<Rasterizer> Create(const geometry::CameraIntrinsics& camera,
                                         const RasterizerOptions& options = {});

  // Resets depth and labels to 0 and rgb to the background colour.
  void Clear();

  // Draws `mesh` posed by cam_from_obj: where its surface is nearer than what is in the buffers,
  // writes its depth, `label` and shaded `base_rgb`. Errors: kInvalidArgument for an invalid mesh
  // (geometry::ValidateMesh); nothing is drawn then.
  util::Status Draw(const geometry::TriangleMesh& mesh, const geometry::Rigid3d& cam_from_obj, int label,
                    const cv::Vec3b& base_rgb);
  // The same with colours from `appearance`. Errors: also kInvalidArgument for vertex colours or
  // texture coordinates whose row count is not V, or a texture that is not CV_8UC3.
  util::Status Draw(const geometry::TriangleMesh& mesh, const geometry::Rigid3d& cam_from_obj, int label,
                    const MeshAppearance& appearance);

  const cv::Mat& depth() const { return depth_; }
  const cv::Mat& labels() const { return labels_; }
  const cv::Mat& rgb() const { return rgb_; }
  const geometry::CameraIntrinsics& camera() const { return camera_; }
  const RasterizerOptions& options() const { return options_; }

 private:
  Rasterizer(const geometry::CameraIntrinsics& camera, const RasterizerOptions& options);


  geometry::CameraIntrinsics camera_;
  RasterizerOptions options_;
  Eigen::Vector3d light_direction_;
  cv::Mat depth_, labels_, rgb_;
};

// Depth image (CV_32FC1, metres, 0 = background) of one mesh alone, with default options.
// Errors: as Rasterizer::Create and Rasterizer::Draw.
util::Result<cv::Mat> RenderDepth(const geometry::TriangleMesh& mesh, const geometry::Rigid3d& cam_from_obj,
                                  const geometry::CameraIntrinsics& camera);

}  // namespace posevote::render
