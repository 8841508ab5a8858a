// BOP dataset records (io/bop.h, io/ply.h, io/keypoints.h) as pipeline types. io sits below
// pipeline, so it defines its own plain types; this is the one place that maps them.
//
// Units stay as io delivers them: metres, pixels. Thread-safety: pure functions.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "posevote/io/bop.h"
#include "posevote/io/keypoints.h"
#include "posevote/io/model_check.h"
#include "posevote/io/ply.h"
#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::pipeline {

// A Frame from a loaded BOP frame: rgb, depth and camera as they are (shared cv::Mat buffers,
// not copies); frame_id "SCENE/IMAGE" with 6-digit ids ("000048/000001") and scene_id, im_id;
// ground_truth in scene_gt.json order. label_map (CV_32SC1 object id per pixel, 0 = background)
// is built from the visible masks when the frame has them (a pixel in two masks takes the later
// instance's id), and left empty otherwise; instance_map likewise, with 1 + the instance's index
// in ground_truth.
Frame ToFrame(const io::BopFrame& bop_frame);

// An ObjectModel from a model mesh (metres), its models_info.json entry and, optionally, its
// keypoints. name "obj_NNNNNN"; vertices and faces from the mesh; diameter and symmetric from
// the info (symmetric: the entry lists a discrete or continuous symmetry); center from the
// keypoints when given, else the info's bounding-box centre; radius = the largest distance
// from that center to a vertex. Errors: kInvalidArgument when the keypoints' obj_id differs
// from the info's, or the mesh has no vertices.
util::Result<ObjectModel> ToObjectModel(const io::MeshData& mesh, const io::BopModelInfo& info,
                                        const io::KeypointSet* keypoints = nullptr);

// The objects of a BOP models folder: MODELS/models_info.json, each listed obj_NNNNNN.ply (mm →
// metres, checked by io::ReadDatasetModel: degenerate faces dropped, never centred) and its
// keypoints from obj_NNNNNN_keypoints.json (io/keypoints.h, what `posevote synth` and `posevote
// keypoints` write) when present, else `num_keypoints` FPS keypoints over the vertices
// (geometry::SelectKeypoints) with the bounding-box centre as center. `reports` (optional)
// receives each model's check report in id order, for the caller to print its warnings.
// Errors: those of models_info.json, of a PLY or of a keypoints file (each names the file);
// kFailedPrecondition for a model the check refuses; kInvalidArgument for a keypoints file with
// another count than `num_keypoints`.
util::Result<ObjectSet> LoadObjectModels(const std::filesystem::path& models_dir, int num_keypoints,
                                         std::vector<io::ModelReport>* reports = nullptr);

// The frames of one split of a BOP dataset, in (scene, image) id order, with their ground truth
// and label maps, and the objects' models: what every command that runs a pipeline over a split
// reads (eval --config, run --dataset, demo, train and its validation). Torch-free.
//
// The pipeline's objects come from `models_dir` (default "models": the meshes with their
// keypoint files); scoring reads the dataset itself (eval::EvaluateBopResults, "models_eval"
// when the dataset has one), as BOP does.
class SplitSource {
 public:
  struct Options {
    std::string split = "test";
    std::string models_dir = "models";
    std::string camera_file;  // io::BopDatasetOptions::camera_file ("" = the reader's choice)
    int num_keypoints = 8;  // FPS keypoints for a model without a keypoints file
    int max_frames = 0;     // at most this many images, the first in id order (0: all)
  };
  // Errors: those of io::BopDataset::Open and of reading the models (each names the file);
  // kInvalidArgument for a keypoints file with another count than num_keypoints; kNotFound
  // (naming the split folder) for a split without images.
  static util::Result<SplitSource> Open(const std::filesystem::path& root, const Options& options);
  static util::Result<SplitSource> Open(const std::filesystem::path& root, const std::string& split, int num_keypoints);
  // In-memory frames (each with ground truth and a label map), e.g. RenderSyntheticFrame.
  static SplitSource FromFrames(std::vector<Frame> frames, ObjectSet objects);

  std::size_t size() const { return frames_ ? end_ - begin_ : images_.size(); }
  const ObjectSet& objects() const { return objects_; }
  // The model check's report of each object read from the dataset (LoadObjectModels; empty for
  // in-memory frames): the caller prints their warnings.
  const std::vector<io::ModelReport>& model_reports() const { return model_reports_; }
  // Frame `index` with rgb, depth, ground truth, the label map from the visible masks and, from a
  // dataset, its scene folder (Frame::scene_dir).
  util::Result<Frame> LoadFrame(std::size_t index) const;
  // (scene_id, im_id) of frame `index` (in-memory frames: (0, index)).
  std::pair<int, int> image(std::size_t index) const;
  // The frames [begin, end) (sharing the dataset).
  SplitSource Slice(std::size_t begin, std::size_t end) const;
  // The dataset the frames come from; nullptr for in-memory frames.
  const io::BopDataset* dataset() const { return dataset_.get(); }
  const std::filesystem::path& root() const { return root_; }

 private:
  std::shared_ptr<const io::BopDataset> dataset_;
  std::filesystem::path root_;
  std::vector<std::pair<int, int>> images_;               // (scene_id, im_id) of a dataset
  std::shared_ptr<const std::vector<Frame>> frames_;      // or in-memory frames
  std::size_t begin_ = 0, end_ = 0;                       // the slice of frames_
  ObjectSet objects_;
  std::vector<io::ModelReport> model_reports_;
};

}  // namespace posevote::pipeline
