// Writing BOP datasets (docs/references.md §7; bop_toolkit docs/bop_datasets_format.md), the
// inverse of io/bop.h: what these functions write, BopDataset reads back to the same values.
//
//   ROOT/camera.json                 WriteBopCamera
//   ROOT/models/obj_NNNNNN.ply       WriteBopModel (ASCII PLY in millimetres)
//   ROOT/models/models_info.json     WriteBopModelsInfo
//   ROOT/test_targets_bop19.json     WriteBopTargets (ComputeBopTargets makes the list)
//   ROOT/SPLIT/NNNNNN/               BopSceneWriter: rgb/IM.png, depth/IM.png (uint16),
//                                    mask/IM_GT.png, mask_visib/IM_GT.png as images are added;
//                                    scene_camera.json, scene_gt.json, scene_gt_info.json at Finish
//
// Units and frames: every argument is in metres, as io/bop.h returns them; the files get
// millimetres (translations, model sizes, diameters, symmetry offsets) written with
// internal::FormatScaledDouble, so the decimal text is the shortest one of the metre value with
// the point moved (no rounding on the way out; the reader's × 0.001 can differ by one ulp).
// Poses are cam_from_obj (cam_R_m2c row-major, cam_t_m2c).
// JSON layout: image and object ids as decimal keys in increasing numeric order, one image per
// line, as bop_toolkit writes them. Output is a pure function of the input: the same values give
// byte-identical files.
//
// scene_gt_info.json (ComputeBopGtInfo) follows bop_toolkit's calc_gt_info.py: the silhouette
// is rendered on a canvas larger than the image, so px_count_all and bbox_obj include the part
// outside the image; px_count_valid counts silhouette pixels inside the image with depth > 0;
// the visible mask is EstimateVisibleMaskBop19 with δ = 15 mm; visib_fract = visib / all
// (0 when all is 0); boxes are [min x, min y, max − min, max − min], [-1, -1, -1, -1] when empty.
//
// Errors: kInvalidArgument for a malformed argument (named), kIoError naming the file that
// cannot be created or written. Thread-safety: free functions keep no state; a BopSceneWriter
// is used by one thread at a time, and different scenes may be written concurrently.
#pragma once

#include <filesystem>
#include <map>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "posevote/geometry/types.h"
#include "posevote/io/bop.h"
#include "posevote/io/ply.h"
#include "posevote/util/status.h"

namespace posevote::io {

// camera.json: fx, fy, cx, cy, width, height and depth_scale (when set).
util::Status WriteBopCamera(const std::filesystem::path& path, const BopCamera& camera);

// The models_info.json entry of a mesh (vertices in metres): the exact diameter (largest
// vertex-to-vertex distance, O(V²)), min and size of the bounding box; no symmetries.
BopModelInfo ComputeBopModelInfo(int obj_id, const Points3f& vertices_m);

// models_info.json, one entry per object (symmetries_discrete / _continuous only when present).
util::Status WriteBopModelsInfo(const std::filesystem::path& path, const std::map<int, BopModelInfo>& infos);

// models_dir/obj_NNNNNN.ply: the mesh (positions in metres, written × 1000) as ASCII PLY with
// the normals, colours and texture coordinates it has. When mesh.texture_file is set and
// `texture_rgb` (CV_8UC3, RGB) is not empty, the texture is written as models_dir/texture_file.
util::Status WriteBopModel(const std::filesystem::path& models_dir, int obj_id, const MeshData& mesh_m,
                           const cv::Mat& texture_rgb = cv::Mat());

// bop19 localisation targets: per image and object, inst_count = instances with
// visib_fract ≥ min_visib_fract (pairs with a count of 0 are left out), ordered by scene, image
// and object id. Images without gt info count every instance.
std::vector<BopTarget> ComputeBopTargets(const std::vector<BopImageInfo>& images, double min_visib_fract = 0.1);
util::Status WriteBopTargets(const std::filesystem::path& path, const std::vector<BopTarget>& targets);

// BOP'19 visibility of a ground-truth rendering (bop_toolkit visibility.py, mode "bop19"):
// visible = D_gt > 0 ∧ (D_gt − D_test ≤ δ ∨ D_test = 0), D the distance images
// depth · √(((u − cx)/fx)² + ((v − cy)/fy)² + 1) with integer u, v, compared in float32.
// depth_test_m and depth_gt_m: CV_32FC1 metres of the same size; returns CV_8UC1 0/255.
cv::Mat EstimateVisibleMaskBop19(const cv::Mat& depth_test_m, const cv::Mat& depth_gt_m,
                                 const geometry::CameraIntrinsics& camera, double delta_m = 0.015);

// scene_gt_info.json entry. silhouette_canvas: CV_8UC1 (non-zero = object) on a canvas that
// holds the image with its top-left pixel at `image_offset`; visible_mask: CV_8UC1 of the
// image size; depth_test: the image's depth (any single-channel type, > 0 = valid).
BopGtInfo ComputeBopGtInfo(const cv::Mat& silhouette_canvas, const cv::Point& image_offset,
                           const cv::Mat& visible_mask, const cv::Mat& depth_test);

// The pixels of one image. Masks are CV_8UC1 (non-zero = inside; written as 0/255), one per
// ground-truth instance in BopImageInfo::ground_truth order (both lists empty, or both complete).
struct BopImageData {
  cv::Mat rgb;    // CV_8UC3 in RGB order, or CV_8UC1 (then written to gray/)
  cv::Mat depth;  // CV_16UC1 png units (mm = value × depth_scale); empty: no depth/ file
  std::vector<cv::Mat> masks;
  std::vector<cv::Mat> masks_visib;
};

// Depth in metres (CV_32FC1, 0 = none) to BOP png units: round(d · 1000 / depth_scale); values
// that do not fit in uint16 become 0 (out of the sensor's range). depth_scale in mm per unit, > 0.
cv::Mat DepthToBopPng(const cv::Mat& depth_m, double depth_scale);

class BopSceneWriter {
 public:
  // Creates ROOT/SPLIT/NNNNNN and its image folders. Errors: kInvalidArgument for a negative
  // scene id or an empty split; kIoError when a folder cannot be created.
  static util::Result<BopSceneWriter> Create(const std::filesystem::path& root, const std::string& split,
                                             int scene_id);

  // Writes the image's PNGs now and keeps its annotations for Finish. info.im_id must be new
  // in this scene; info.camera (fx, fy, cx, cy) gives cam_K; info.depth_scale, cam_from_world
  // (when set) and ground_truth (with info, when every instance has one) are written.
  // Errors: kInvalidArgument for a repeated image id, images of the wrong type or differing
  // sizes, a mask count that does not match the ground truth, or gt info on some instances only.
  util::Status AddImage(const BopImageInfo& info, const BopImageData& data);

  // Writes scene_camera.json, scene_gt.json and (when the images have gt info) scene_gt_info.json.
  util::Status Finish() const;

  const std::filesystem::path& path() const { return path_; }

 private:
  explicit BopSceneWriter(std::filesystem::path path) : path_(std::move(path)) {}
  std::filesystem::path path_;
  std::map<int, BopImageInfo> images_;
};

}  // namespace posevote::io
