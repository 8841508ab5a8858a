// The objects of a BOP dataset as posevote writes them (`posevote synth`, `posevote dataset
// add-object`; docs/datasets.md), one way for both:
//
//   ROOT/models/obj_NNNNNN.ply            the mesh (ASCII, mm, normals, colours / texture)
//   ROOT/models/obj_NNNNNN_keypoints.json FPS keypoints with the bounding-box centre first
//                                         (io/keypoints.h, geometry::SelectKeypoints)
//   ROOT/models/models_info.json          diameter, min, size, symmetries
//   ROOT/models_eval/...                  the same surface without colours, resampled for the
//                                         errors (EvalModelMesh), and its own models_info.json
//   ROOT/posevote_objects.json            where each object came from (below)
//
// posevote_objects.json: {"format": "posevote_objects", "version": 1, "objects": [
//   {"obj_id": 1, "name": "l_block", "source": "built-in"},
//   {"obj_id": 7, "name": "bunny", "source": "/abs/path/bunny.ply", "scale": 1, "centred": true}]}
// in increasing obj_id; "scale" (metres per file unit) and "centred" (the origin was moved to
// the bounding-box centre, so poses are of the centred model) only for files.
//
// Every file is written atomically (util::WriteFileAtomically). Thread-safety: the functions
// keep no state; AddObjectToDataset takes the dataset's writer lock (kDatasetLockFile).
#pragma once

#include <filesystem>
#include <map>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "posevote/io/bop.h"
#include "posevote/io/model_check.h"
#include "posevote/io/ply.h"
#include "posevote/util/status.h"

namespace posevote::io {

inline constexpr const char* kDatasetObjectsFile = "posevote_objects.json";

struct DatasetObject {
  int obj_id = 0;
  std::string name;
  std::string source;    // "built-in", or the absolute path of the PLY file
  double scale = 0;      // metres per file unit (files only)
  bool centred = false;  // files only
};

// BOP's models_eval meshes are the models "uniformly" resampled (bop_toolkit's
// scripts/remesh_models_for_eval.py: MeshLab's Uniform Mesh Resampling, a marching-cubes surface
// of the signed distance field with 0.25 mm cells, then quadric edge-collapse decimation to 2.5 %
// of the faces), so that an error averaged over the vertices (ADD, ADD-S, MSSD, MSPD) is an
// average over the surface. Without MeshLab, posevote keeps the model's surface and vertices and
// splits every edge longer than kEvalModelMaxEdgeFraction × diameter (geometry::SplitLongEdges,
// after welding coincident vertices): coarse faces get vertices spread over them, every vertex
// lies on the original surface, and a model finer than that is left as it is (nothing is
// decimated). docs/datasets.md.
inline constexpr double kEvalModelMaxEdgeFraction = 0.05;
// The models_eval mesh of a model (metres): welded, edges split to ≤ kEvalModelMaxEdgeFraction ×
// its diameter, area-weighted vertex normals. Geometry only.
MeshData EvalModelMesh(const MeshData& mesh_m);

// ROOT/models/obj_NNNNNN.ply (+ texture), its keypoints file (`num_keypoints` FPS keypoints) and,
// with `eval_models`, ROOT/models_eval/obj_NNNNNN.ply (EvalModelMesh). Errors: those of the writers, and
// kInvalidArgument when the mesh has fewer than `num_keypoints` distinct vertices.
util::Status WriteDatasetObjectFiles(const std::filesystem::path& root, int obj_id, const MeshData& mesh_m,
                                     const cv::Mat& texture_rgb, int num_keypoints, bool eval_models);

// ROOT/models/models_info.json and, with `eval_models`, ROOT/models_eval/models_info.json.
util::Status WriteDatasetObjectInfos(const std::filesystem::path& root, const std::map<int, BopModelInfo>& infos,
                                     bool eval_models);

// ROOT/posevote_objects.json.
util::Status WriteDatasetObjects(const std::filesystem::path& root, const std::vector<DatasetObject>& objects);
// Its entries; empty when ROOT has none. Errors: kParseError naming the file and the field.
util::Result<std::vector<DatasetObject>> ReadDatasetObjects(const std::filesystem::path& root);

struct AddObjectOptions {
  int obj_id = -1;         // -1: from the file name obj_NNNNNN.ply, else the largest id + 1
  bool replace = false;    // an id that models_info.json lists is refused unless set
  int num_keypoints = 8;
  std::vector<std::string> symmetries;  // ParseSymmetrySpecs
  std::string name;        // default: the file's stem
};

struct AddObjectSummary {
  int obj_id = 0;
  bool replaced = false;
  bool eval_models = false;  // models_eval/ was written too
  BopModelInfo info;
};

// Puts a checked model (ReadCheckedModel; a refused one is refused here with its report's
// status) into the BOP dataset at ROOT: the files above, models_info.json (models_eval's too
// when the dataset has models_eval/ or no models yet) and posevote_objects.json updated.
// Errors: kFailedPrecondition for a refused model, a dataset whose posevote_dataset.json says it
// is incomplete, or another writer's lock; kAlreadyExists for an id that is taken (without
// `replace`); kInvalidArgument for a bad id, symmetry or keypoint count; the readers' errors for
// an existing models_info.json or posevote_objects.json that is not valid; kIoError for writes.
util::Result<AddObjectSummary> AddObjectToDataset(const std::filesystem::path& root, const CheckedModel& model,
                                                  const cv::Mat& texture_rgb, const AddObjectOptions& options);

// The texture of a model with texture coordinates (its "comment TextureFile NAME", beside the
// PLY) as CV_8UC3 RGB; an empty Mat for a model without one. Errors: kNotFound naming the PLY and
// the texture when it is missing or cannot be decoded.
util::Result<cv::Mat> ReadModelTexture(const std::filesystem::path& ply, const MeshData& mesh);

// The id of a BOP model file name "obj_NNNNNN.ply" (1 to 9 digits), or -1.
int ObjIdFromModelFileName(const std::filesystem::path& model);

}  // namespace posevote::io
