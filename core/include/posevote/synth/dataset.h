// Synthetic BOP datasets (`posevote synth`): textured procedural objects (and any PLY models)
// standing on a textured table in front of a textured wall, seen by a simulated RGB-D sensor,
// written with io/bop_writer.h as a complete BOP dataset (split "test"). docs/synth.md explains
// the models behind each step and the knobs.
//
// Per scene: a seeded subset of the objects, each resting on one of its six bounding-box faces
// with a random yaw, packed around the table centre without interpenetration (their footprint
// circles may not overlap, but they stand close, so in the images they occlude each other); a
// table and a wall texture; a light direction. Per frame: a camera on a random viewpoint looking
// at the table centre (distance, elevation, azimuth, roll from the options), cam_R_w2c and
// cam_t_w2c written (world = table frame, z up).
// Sensor model: depth = rendered Z, then Kinect-like axial noise σ(z) = a + b·(z − z0)² (Nguyen,
// Izadi, Lovell 2012), disparity quantisation (step 1/8 px for f·baseline), missing depth beyond
// the range, at depth discontinuities (both sides of an edge, 1–2 px, random) and in random
// blobs and single pixels; colour: Lambert shading, per-frame exposure, Gaussian pixel noise.
// Ground truth comes from the noise-free renderings: masks from each object rendered alone (on
// a canvas as large as its projection), visible masks by BOP'19 visibility against the noisy
// depth with δ = 15 mm, gt info as bop_toolkit's calc_gt_info computes it.
// Reproducibility: every random choice comes from generators seeded by (seed, scene, frame),
// so the same options give byte-identical files for any thread count.
// Thread-safety: GenerateSyntheticDataset may run concurrently on different output folders.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "posevote/io/bop.h"
#include "posevote/io/ply.h"
#include "posevote/util/status.h"

namespace posevote::synth {

// What GenerateSyntheticDataset does with an output folder that already holds files (its lock
// file aside). Whatever the mode, the folder is locked while it is written (a second writer is
// refused), every file is written atomically, and ROOT/posevote_dataset.json
// (io/dataset_record.h) says `complete: false` until the last file is in place.
enum class SyntheticOutputMode {
  kNew,        // refuse a folder that is not empty (kAlreadyExists)
  kOverwrite,  // remove what synth writes there (posevote_dataset.json, camera.json, models/,
               // models_eval/, posevote_objects.json, test/, test_targets_bop19.json; nothing
               // else), then write
  kResume,     // continue the run the folder's record describes: the same arguments (kInvalidArgument
               // naming the first that differs); its finished scenes are kept, the rest written.
               // An empty folder is a new run; a non-empty one without a record is kAlreadyExists
};

struct SyntheticDatasetOptions {
  int num_scenes = 1;
  int frames_per_scene = 10;
  std::uint64_t seed = 0;
  // Image size; the intrinsics are YCB-Video's K1 scaled by width/640 and height/480.
  int width = 640, height = 480;
  // Extra PLY models (all *.ply files of the folder, sorted by name), positions × models_scale
  // to metres (0.001: BOP models are in mm). Empty: built-in objects only. Each goes through
  // io::CheckModel (io/model_check.h): a model under 5 mm or over 5 m across is refused unless
  // models_scale_given; models_center moves each model's origin to its bounding-box centre.
  std::filesystem::path models_dir;
  double models_scale = 0.001;
  bool models_scale_given = false;
  bool models_center = false;
  // Which objects: the six built-ins (unless !builtin) and the --models files. A file named
  // obj_NNNNNN.ply keeps that id; the others get the smallest free ids from 7 up, in name order.
  // `objects` (ids) chooses the scenes' objects among them; empty: all of them.
  bool builtin = true;
  std::vector<int> objects;
  // Objects per scene, drawn from the chosen ones without repetition. Values the user gave
  // (*_given): min_objects more than there are is an error, max_objects more than there are is
  // lowered to their number with a warning. Defaults: with `objects`, every chosen object in
  // every scene (min = max = their number; with max_objects given, min = min(3, max)); without,
  // 3 to 6, lowered to the number of objects there are.
  int min_objects = 3, max_objects = 6;
  bool min_objects_given = false, max_objects_given = false;
  // Copies of each drawn object per scene (`synth --instances`): each placed on its own spot of
  // the table like any other object, with its own scene_gt.json entry and masks; the objects
  // per scene above count distinct objects.
  int instances = 1;
  // Camera: distance to the table centre (m), elevation above the table (deg).
  double min_distance_m = 0.55, max_distance_m = 1.1;
  double min_elevation_deg = 25, max_elevation_deg = 70;
  // Sensor: axial noise σ(z) = a + b·(z − 0.4 m)² (m), disparity quantisation with f·baseline
  // (px·m; 0 = none), valid range (m), random missing pixels (fraction) and blobs per frame.
  double noise_a_m = 0.0012, noise_b_per_m = 0.0019;
  double disparity_focal_baseline = 580.0 * 0.075;
  double min_range_m = 0.25, max_range_m = 3.5;
  double dropout_fraction = 0.003;
  int hole_blobs = 3;
  double edge_hole_probability = 0.6;  // per pixel at a depth step of more than 2 cm
  double depth_scale = 0.1;            // mm per png unit (YCB-Video's)
  double rgb_noise_sigma = 2.0;        // 0–255 units
  int num_threads = 1;                 // renderer threads (output independent of it)
  // Not part of the dataset's arguments (the files do not depend on them):
  SyntheticOutputMode output = SyntheticOutputMode::kNew;
  std::function<void(const std::string&)> warning;  // each warning, one line (e.g. a model check's)
};

// The built-in objects: id, name, mesh with vertex colours (metres), symmetries.
struct SyntheticModel {
  int obj_id = 0;
  std::string name;
  std::string source = "built-in";  // or the PLY file's absolute path
  double scale = 0;                 // files: metres per file unit
  bool centred = false;             // files: the origin was moved to the box centre
  io::MeshData mesh;  // metres; vertex colours or texture coordinates (+ texture)
  cv::Mat texture;    // CV_8UC3 RGB when the mesh has texture coordinates, else empty
  std::vector<geometry::Rigid3d> symmetries_discrete;
  std::vector<io::BopContinuousSymmetry> symmetries_continuous;
};

// Six built-in objects (ids 1–6), each coloured with its own pattern:
//   1 "l_block"      L prism, stripes (no symmetry);
//   2 "can"          cylinder, colour rings along its axis (continuous symmetry about z);
//   3 "handle_box"   box with an off-centre handle, checker (no symmetry);
//   4 "box"          box, colour by |x|, |y|, |z| (discrete: the three 180° turns);
//   5 "hex_prism"    hexagonal prism, colour by |z| and the face (discrete: 6 turns about z,
//                    and the flips that go with them);
//   6 "striped_can"  cylinder with a single coloured band along one side (no symmetry).
std::vector<SyntheticModel> BuiltInSyntheticModels();

// Progress of GenerateSyntheticDataset, called after each scene.
struct SyntheticProgress {
  int scene = 0, num_scenes = 0, frames_done = 0;
  double seconds = 0;  // since the start
};

struct SyntheticDatasetSummary {
  int num_objects = 0;
  int num_frames = 0;
  int num_instances = 0;
  int num_occluded = 0;  // instances with visib_fract < 0.95 from another object's occlusion
  int scenes_kept = 0;   // scenes an earlier run had finished (kResume); not in the counts above
  double seconds = 0;
};

// Writes ROOT/camera.json, models/ and models_eval/ (io/dataset_objects.h: obj_NNNNNN.ply,
// obj_NNNNNN_keypoints.json: FPS 8 + center, models_info.json), posevote_objects.json (which id
// is which built-in or file), test/NNNNNN/ scenes and test_targets_bop19.json, then
// posevote_dataset.json with `complete: true` (ROOT/.posevote_synth.lock stays: the lock file).
// Only the chosen objects (`objects`) are written.
// Errors: kInvalidArgument for bad options (named: an unknown id in `objects`, min_objects
// more than the objects chosen, two files with one id) or --resume with other arguments;
// kAlreadyExists for a folder that is not empty (see SyntheticOutputMode); kFailedPrecondition
// when another process holds the folder's lock (its pid named) or a model is refused by the
// model check; kNotFound for a --models folder without a *.ply file; the error of a PLY model
// that cannot be read; kIoError for files that cannot be written (named, with the OS reason).
util::Result<SyntheticDatasetSummary> GenerateSyntheticDataset(
    const std::filesystem::path& root, const SyntheticDatasetOptions& options,
    const std::function<void(const SyntheticProgress&)>& progress = {});

}  // namespace posevote::synth
