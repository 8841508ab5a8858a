// BOP datasets on disk (docs/references.md §7; bop_toolkit docs/bop_datasets_format.md):
//
//   ROOT/camera[_TYPE].json           fx fy cx cy (or cam_K), width, height, depth_scale
//   ROOT/models[_eval]/models_info.json, obj_NNNNNN.ply (millimetres)
//   ROOT/test_targets_bop19.json      [{scene_id, im_id, obj_id, inst_count}, ...]
//   ROOT/SPLIT/NNNNNN/scene_camera.json, scene_gt.json, scene_gt_info.json,
//                     rgb/ (or gray/), depth/, mask/, mask_visib/
//
// Opening a dataset reads camera[_TYPE].json and models_info.json and lists the scene folders
// of the split; it parses no scene file, so a split with 100k images opens in milliseconds.
// Each scene's JSON files are parsed once, on the first call that needs them, and kept;
// images are read only by LoadFrame.
//
// Units and frames: everything returned is in metres, radians and pixels. The files' mm become
// metres here: cam_t_m2c / 1000, model sizes / 1000, depth = png value × depth_scale / 1000
// (depth_scale is mm per png unit, from each image's scene_camera entry; 0 stays 0 = no depth).
// Poses are cam_from_obj: x_cam = R · x_obj + t with R = cam_R_m2c (row-major) and
// t = cam_t_m2c; the camera is OpenCV's (x right, y down, z forward).
//
// Errors. Each message names the file and the JSON key of the bad value, e.g.
//   ROOT/test/000001/scene_gt.json: key "12"[0].cam_R_m2c: expected 9 numbers, got 6
// with these codes:
//   kNotFound         a file, split, scene, image or object id that does not exist;
//   kParseError       invalid JSON, a missing key, a wrong type or array length, an image file
//                     that cannot be decoded;
//   kInvalidArgument  a value out of its domain: an object id that models_info.json does not
//                     list, a rotation that is not one, a non-positive depth_scale or focal
//                     length, an image of the wrong type or size.
// Failures stay local where they can: a scene whose JSON does not parse fails only that scene;
// an image entry with a bad key fails only that image; a missing or unreadable image fails only
// LoadFrame of that image. ValidateDataset reports every problem of a dataset as diagnostics.
//
// Mapping to the pipeline (pipeline/dataset.h converts): BopFrame → pipeline::Frame (rgb, depth,
// camera, frame_id "SCENE/IMAGE", ground_truth; label_map from the visible masks);
// BopGroundTruth → pipeline::ObjectGroundTruth; MeshData + BopModelInfo (+ KeypointSet) →
// pipeline::ObjectModel.
//
// Thread-safety: a BopDataset may be shared by threads; every const member function is safe to
// call concurrently (the lazy scene parse happens once per scene under std::call_once).
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "posevote/geometry/types.h"
#include "posevote/io/ply.h"
#include "posevote/util/diagnostics.h"
#include "posevote/util/status.h"

namespace posevote::io {

// camera[_TYPE].json: the dataset's default camera.
struct BopCamera {
  geometry::CameraIntrinsics intrinsics;  // pixels; width and height of the sensor images
  std::optional<double> depth_scale;      // mm per depth unit, when the file gives one
};

// A continuous rotational symmetry: rotation by any angle about `axis` through `offset_m`.
struct BopContinuousSymmetry {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // as in the file (BOP writes unit axes)
  Eigen::Vector3d offset_m = Eigen::Vector3d::Zero();
};

// One entry of models_info.json. Lengths in metres (the file's mm / 1000).
struct BopModelInfo {
  int obj_id = 0;
  double diameter_m = 0;                               // largest vertex-to-vertex distance
  Eigen::Vector3d min_m = Eigen::Vector3d::Zero();     // min_x, min_y, min_z
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();    // size_x, size_y, size_z
  std::vector<geometry::Rigid3d> symmetries_discrete;  // obj_from_obj, translation in metres
  std::vector<BopContinuousSymmetry> symmetries_continuous;
  // posevote's own key "posevote_source" (other readers ignore it): where the model came from,
  // "built-in NAME" or the PLY file's absolute path (posevote_objects.json, io/dataset_objects.h);
  // "" when the entry has none.
  std::string posevote_source;

  bool symmetric() const { return !symmetries_discrete.empty() || !symmetries_continuous.empty(); }
  // The centre of the bounding box (BOP models are centred there, so about zero).
  Eigen::Vector3d BoxCenter() const { return min_m + 0.5 * size_m; }
};

// One entry of scene_gt_info.json (pixels; boxes are [x, y, width, height], [-1, -1, -1, -1]
// when nothing is visible).
struct BopGtInfo {
  std::array<int, 4> bbox_obj = {-1, -1, -1, -1};
  std::array<int, 4> bbox_visib = {-1, -1, -1, -1};
  int px_count_all = 0;
  int px_count_valid = 0;
  int px_count_visib = 0;
  double visib_fract = 0;
};

// One object instance of an image (scene_gt.json entry, with its scene_gt_info.json entry).
struct BopGroundTruth {
  int obj_id = 0;
  geometry::Rigid3d cam_from_obj;  // metres
  std::optional<BopGtInfo> info;   // when the scene has scene_gt_info.json
};

// Everything about one image except its pixels.
struct BopImageInfo {
  int scene_id = 0;
  int im_id = 0;
  // cam_K of scene_camera.json; width and height from camera[_TYPE].json (LoadFrame replaces
  // them with the size of the image as read, which is what counts: crops differ).
  geometry::CameraIntrinsics camera;
  double depth_scale = 1.0;                         // mm per depth png unit
  std::optional<geometry::Rigid3d> cam_from_world;  // cam_R_w2c / cam_t_w2c (metres), when given
  bool has_ground_truth = false;                    // the scene has scene_gt.json
  std::vector<BopGroundTruth> ground_truth;         // in scene_gt.json order: index = gt_id
};

// What LoadFrame reads besides the annotations.
struct BopFrameOptions {
  bool rgb = true;
  bool depth = true;
  bool masks = false;        // mask/IMAGE_GT.png: the whole silhouette of each instance
  bool masks_visib = false;  // mask_visib/IMAGE_GT.png: its visible part
};

struct BopFrame {
  BopImageInfo info;
  cv::Mat rgb;                 // CV_8UC3, RGB order; a gray/ image is replicated to 3 channels
  bool gray = false;           // the image came from gray/
  cv::Mat depth;               // CV_32FC1, metres, 0 = no depth
  std::vector<cv::Mat> masks;  // one CV_8UC1 per ground-truth instance: 255 inside, 0 outside
  std::vector<cv::Mat> masks_visib;
};

// One localisation target of test_targets_bop19.json (bop24 files have no obj_id/inst_count:
// they read as 0).
struct BopTarget {
  int scene_id = 0;
  int im_id = 0;
  int obj_id = 0;
  int inst_count = 0;
};

struct BopDatasetOptions {
  std::string split = "test";  // folder under the root: test, val, train_pbr, test_primesense, ...
  // camera file under the root; empty chooses: camera_TYPE.json for a split "NAME_TYPE" when it
  // exists, else camera.json, else the only camera*.json (several: an error that lists them).
  std::string camera_file;
  std::string models_dir = "models";  // or "models_eval"
};

struct BopValidateOptions;
struct CheckedModel;  // io/model_check.h

class BopDataset {
 public:
  // Reads the camera file and models_info.json and lists the split's scene folders (6-digit
  // names). Errors: kNotFound (root, split, camera file or models_info.json missing; the message
  // lists the splits or camera files that do exist), and any error of those two files;
  // kFailedPrecondition when ROOT/posevote_dataset.json (io/dataset_record.h) says that the
  // posevote writer of the dataset did not finish it.
  static util::Result<BopDataset> Open(const std::filesystem::path& root, const BopDatasetOptions& options = {});

  // Movable, not copyable; a moved-from dataset may only be destroyed or assigned to.
  BopDataset(BopDataset&&) noexcept;
  BopDataset& operator=(BopDataset&&) noexcept;
  ~BopDataset();

  const std::filesystem::path& root() const;
  std::filesystem::path split_path() const;
  const BopDatasetOptions& options() const;
  const BopCamera& camera() const;
  std::filesystem::path camera_path() const;

  // models_info.json by object id.
  const std::map<int, BopModelInfo>& model_infos() const;
  std::filesystem::path ModelPath(int obj_id) const;  // MODELS/obj_NNNNNN.ply
  // Reads a model in metres and checks it (ReadDatasetModel, io/model_check.h: millimetres,
  // never centred; degenerate faces dropped, normals repaired), once: later calls return the
  // same model. Thread-safe. Errors: kNotFound for an id that models_info.json does not list,
  // those of the PLY, and kFailedPrecondition for a model the check refuses (its extent is not
  // that of an object in millimetres; the message names the file, the diameter and the fix).
  util::Result<CheckedModel> LoadCheckedModel(int obj_id) const;
  util::Result<MeshData> LoadModel(int obj_id) const;  // LoadCheckedModel's mesh

  // Scene ids of the split, ascending (from the folder names; no file is parsed).
  const std::vector<int>& scene_ids() const;
  std::filesystem::path ScenePath(int scene_id) const;
  // Parses the scene's JSON files on first use. Image ids ascending, from scene_camera.json
  // (images with a broken entry included: their ImageInfo reports the problem). Errors:
  // kNotFound for an unknown scene, or the error of scene_camera.json, scene_gt.json or
  // scene_gt_info.json when one is unreadable or not valid JSON.
  util::Result<std::vector<int>> ImageIds(int scene_id) const;
  // The annotations of one image. Errors: those of ImageIds, kNotFound for an unknown image,
  // or the first problem of that image's entries.
  util::Result<BopImageInfo> ImageInfo(int scene_id, int im_id) const;
  // ImageInfo plus the images `options` asks for. Errors: those of ImageInfo; kNotFound for a
  // missing image file; kParseError for one that cannot be decoded; kInvalidArgument for a
  // depth image that is not 16-bit single-channel, or images whose sizes differ.
  util::Result<BopFrame> LoadFrame(int scene_id, int im_id, const BopFrameOptions& options = {}) const;
  // Every problem of the scene's JSON files (parses the scene if needed).
  util::Diagnostics SceneDiagnostics(int scene_id) const;

  // Reads ROOT/`file_name` (test_targets_bop19.json or test_targets_bop24.json).
  util::Result<std::vector<BopTarget>> LoadTargets(const std::string& file_name = "test_targets_bop19.json") const;

  struct Impl;  // implementation detail (io/bop.cc)

 private:
  friend util::Diagnostics ValidateDataset(const BopDataset& dataset, const BopValidateOptions& options);
  friend util::Diagnostics ValidateDataset(const std::filesystem::path& root, const BopDatasetOptions& dataset_options,
                                           const BopValidateOptions& options);
  explicit BopDataset(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// A BOP id as the format's folder and file names write it: six digits, zero-padded
// (BopId(42) == "000042"; scene folders, obj_NNNNNN.ply, mask files).
std::string BopId(int id);

// Reads a test-targets file: a JSON list of {"scene_id", "im_id", "obj_id", "inst_count"}
// (bop19) or {"scene_id", "im_id"} (bop24). Errors name the file and the key ("[3].obj_id").
util::Result<std::vector<BopTarget>> ReadBopTargets(const std::filesystem::path& path);

// --- Parsing from text ------------------------------------------------------------------------
// The same parsers as BopDataset and ReadBopTargets, for a file's text (used by the fuzz targets
// under fuzz/, and by callers that hold the bytes). `file` names the text in messages; the
// checks, codes and messages are those of the file readers, and the first problem is the error.

// camera[_TYPE].json.
util::Result<BopCamera> ParseBopCamera(std::string_view text, const std::string& file);
// models_info.json, by object id.
util::Result<std::map<int, BopModelInfo>> ParseBopModelsInfo(std::string_view text, const std::string& file);
// test_targets_bop19.json (or _bop24).
util::Result<std::vector<BopTarget>> ParseBopTargets(std::string_view text, const std::string& file);

// The JSON files of one scene folder, as text; an absent optional file is one the folder lacks.
struct BopSceneText {
  std::filesystem::path folder;  // names the files in messages (FOLDER/scene_gt.json)
  std::string scene_camera;
  std::optional<std::string> scene_gt;
  std::optional<std::string> scene_gt_info;
};

// One scene as BopDataset::ImageInfo reads it: every image of scene_camera.json, ascending
// im_id. `camera` gives the image size, `models` the object ids scene_gt.json may name.
util::Result<std::vector<BopImageInfo>> ParseBopScene(const BopSceneText& text, int scene_id, const BopCamera& camera,
                                                      const std::map<int, BopModelInfo>& models);

// ParseBopScene of the files of a scene folder (scene_gt.json and scene_gt_info.json when
// present), outside a BopDataset, e.g. the scenes `synth --resume` finished earlier. Errors:
// those of reading the files (kNotFound for a missing scene_camera.json) and of ParseBopScene.
util::Result<std::vector<BopImageInfo>> ReadBopScene(const std::filesystem::path& folder, int scene_id,
                                                     const BopCamera& camera, const std::map<int, BopModelInfo>& models);

// A BOP depth image (CV_16UC1) in metres: value × depth_scale_mm / 1000 as float, 0 stays 0
// (what LoadFrame returns). PV_CHECKs the type.
cv::Mat DepthToMetres(const cv::Mat& depth_png, double depth_scale_mm);

// Reads one image of a camera of camera_width × camera_height pixels: its PNG, JPEG or TIFF
// header first, refused before decoding when it is wider or taller than the camera or holds
// more than 2^26 pixels (kInvalidArgument "PATH: PNG header gives W×H pixels, larger than the
// camera's w×h (CAMERA_SOURCE); not decoded"); then decoded by cv::imread with `imread_flags`
// (kParseError naming the file when it does not decode or decodes to another size than its
// header's). The BOP reader reads every frame image this way; so does `posevote run`.
util::Result<cv::Mat> ReadCameraImage(const std::filesystem::path& path, int imread_flags, int camera_width,
                                      int camera_height, const std::string& camera_source);

// Reads a camera[_TYPE].json on its own (the file BopDataset::Open reads), e.g. the camera of a
// single frame for `posevote run`. Errors name the file and the key, as BopDataset's.
util::Result<BopCamera> ReadBopCamera(const std::filesystem::path& path);

// Reads a models_info.json on its own (lengths in metres), keyed by object id. Errors name the
// file and the key ("\"3\".diameter: ...").
util::Result<std::map<int, BopModelInfo>> ReadBopModelsInfo(const std::filesystem::path& path);

struct BopValidateOptions {
  bool check_image_files = true;  // every image's rgb/gray and depth file exists
  bool decode_images = false;     // ... and decodes, with the right type and size (slow: reads them all)
  bool check_masks = false;       // every instance's mask and mask_visib file exists
  bool load_models = false;       // every model of models_info.json reads as a mesh (else: exists)
  bool check_targets = true;      // test_targets_bop19.json, when present, names existing images and objects
};

// Scans a whole dataset and reports every problem it finds, one diagnostic each (file, key,
// message); a clean dataset gives no errors. Warnings: a scene without scene_gt.json.
util::Diagnostics ValidateDataset(const BopDataset& dataset, const BopValidateOptions& options = {});
// Opens `root` first. When that fails, the result is every problem of the dataset-level files
// (camera file, models_info.json) and the scan stops there.
util::Diagnostics ValidateDataset(const std::filesystem::path& root, const BopDatasetOptions& dataset_options,
                                  const BopValidateOptions& options = {});

}  // namespace posevote::io
