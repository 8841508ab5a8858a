// Synthetic scenes with known truth: a set of procedural objects (synth/shapes.h) and seeded
// RGB-D frames of them, rendered by render::Rasterizer. They feed the oracle predictor, the
// tests and the `demo`/`synth` commands without any dataset on disk.
//
// Frames and units: object models in their object frame (metres, origin at the bounding-box
// centre); poses cam_from_obj; depth in metres (Z, 0 = no surface). Every output is a pure
// function of its inputs and seed: the same call gives bit-identical frames on one build.
// Thread-safety: pure functions; safe to call from several threads at once.
#pragma once

#include <cstdint>

#include "posevote/geometry/mesh.h"
#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::synth {

struct SyntheticObjectsOptions {
  int num_keypoints = 8;       // K keypoints per object (FPS over the vertices), besides the center
  double max_edge_m = 0.01;    // mesh subdivision: the vertices are the model points (about 1 cm apart)
  int cylinder_segments = 32;  // corners of the cylinder's polygon (even, so the diameter is attained)
};

// Objects with ids 1..num_objects. The shapes cycle through four procedural models, sized like
// YCB-Video objects (about 0.1–0.15 m diameter); every further cycle is scaled by 0.85:
//   id 1 "l_block"     an L prism 0.12 × 0.08 m, arms 0.04 m thick, 0.05 m deep (asymmetric);
//   id 2 "can"         a cylinder r = 0.035 m, h = 0.11 m (continuous symmetry: symmetric = true);
//   id 3 "handle_box"  a box 0.09 × 0.06 × 0.05 m with an off-centre 0.03 × 0.02 × 0.025 m block
//                      on one face (asymmetric);
//   id 4 "box"         a box 0.10 × 0.07 × 0.035 m (a discrete symmetry group of order 4, so
//                      symmetric = true, as YCB-Video does for 036_wood_block);
// names get a suffix "_2", "_3", ... from the second cycle on. For each object: vertices and
// faces of the mesh; keypoints = geometry::SelectKeypoints(vertices, num_keypoints); center =
// bounding-box centre (zero); diameter and radius from geometry::ComputeModelInfo.
// Errors: kInvalidArgument for num_objects < 1, num_keypoints < 0, max_edge_m < 0 or
// cylinder_segments < 3 (or more keypoints than a mesh has vertices).
util::Result<pipeline::ObjectSet> MakeSyntheticObjects(int num_objects, const SyntheticObjectsOptions& options = {});

// The triangle mesh of an ObjectModel (a copy of its vertices and faces).
geometry::TriangleMesh ObjectMesh(const pipeline::ObjectModel& object);

struct SyntheticSceneOptions {
  int width = 640, height = 480;
  // YCB-Video's K1 (docs/references.md §4.1: real videos < 60, all synthetic and test frames).
  double fx = 1066.778, fy = 1067.487, cx = 312.9869, cy = 241.3109;
  // Objects per frame: 0 = every object of the set, otherwise a seeded random subset of this size.
  int objects_per_frame = 0;
  // Distance range of the object centres along the optical axis (Z, metres).
  double min_depth_m = 0.5, max_depth_m = 1.2;
  // Projected bounding discs may overlap by up to this fraction of the sum of their radii
  // (0: no overlap at all, so no object can occlude another).
  double max_disc_overlap = 0.2;
  // Each object must keep at least this fraction of its unoccluded silhouette visible.
  double min_visible_fraction = 0.6;
  // Placement attempts per object before the frame is started over, and frame restarts before
  // the call gives up with kDegenerate.
  int max_attempts_per_object = 200;
  int max_restarts = 20;
  // A "table" plane behind and below the objects (label 0), so that the background has depth.
  // Its normal n = (0, −sin(tilt), −cos(tilt)) faces the camera (tilt in [0, 60] degrees; a
  // larger tilt is a table seen more from above), and it passes `table_gap_m` behind the
  // farthest object's bounding sphere along n.
  bool table = true;
  double table_tilt_deg = 35.0;
  double table_gap_m = 0.03;
  // Zero-mean Gaussian noise added to every non-zero depth pixel (metres; 0 = exact depth).
  // Noisy values are clamped to at least 1 mm, so the valid set does not change.
  double depth_noise_m = 0.0;
};

// The default scene seen by a camera of `width` × `height` pixels: the intrinsics scaled by
// width / 640 (a network's input size, e.g. DFTr-tiny's 160 × 120).
inline SyntheticSceneOptions SceneOptionsForImage(int width, int height) {
  SyntheticSceneOptions scene;
  const double scale = static_cast<double>(width) / scene.width;
  scene.width = width;
  scene.height = height;
  scene.fx *= scale;
  scene.fy *= scale;
  scene.cx *= scale;
  scene.cy *= scale;
  return scene;
}

// One seeded frame of `objects`. Placement, in id order of the chosen objects:
//   rotation uniform on SO(3) (Shoemake's uniform unit quaternion); center depth Z uniform in
//   [min_depth_m, max_depth_m]; the center's pixel uniform over the pixels where the object's
//   projected bounding disc (radius f·r/√(Z² − r²), r = ObjectModel::radius, f = max(fx, fy),
//   enlarged by 10% for off-axis stretch) lies inside the image. A try is rejected when the disc
//   overlaps an earlier one by more than max_disc_overlap, when the bounding spheres intersect
//   (so objects never interpenetrate), or when a vertex projects outside the image (so no
//   silhouette is cut by the border). cam_from_obj.translation = p − R·center, p the sampled
//   center position.
// Then every object is rendered with its colour (a fixed palette by id) and label = obj_id, and
// the table behind them. When some object shows less than min_visible_fraction of its own
// silhouette, all objects are placed again. The result has rgb (RGB), depth, camera,
// frame_id "synthetic_<seed>", label_map and ground_truth (one entry per drawn object, in id
// order).
// Errors: kInvalidArgument for invalid options, an empty object set or an object without faces;
// kDegenerate when no valid placement is found within the attempt budget (objects too large
// for the view).
util::Result<pipeline::Frame> RenderSyntheticFrame(const pipeline::ObjectSet& objects, const SyntheticSceneOptions& options,
                                         std::uint64_t seed);

}  // namespace posevote::synth
