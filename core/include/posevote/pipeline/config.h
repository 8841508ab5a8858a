// The pipeline's top-level configuration (docs/architecture.md §4) and how a config file becomes a
// validated PipelineOptions: parse → apply --set overrides → load the plugin libraries on the
// search path → validate every section against its schema (plugins' own schemas included).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/config/schema.h"
#include "posevote/geometry/pyramid.h"
#include "posevote/pipeline/instances.h"
#include "posevote/plugin/loader.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/diagnostics.h"

namespace posevote::pipeline {

// The per-pixel normal estimator of the preprocess (geometry/normals.h); `normals:` in the schema
// reads and writes the words reference, pcl, none.
enum class NormalEstimator {
  kReference,  // "reference": the normalSpeed port the reference code uses
  kPcl,        // "pcl": PCL's integral-image estimator
  kNone,       // "none": no normals (the cloud's normal rows are 0)
};

// The arithmetic of training's forward and backward passes (`train.precision`): float32, or
// bfloat16 autocast for the convolutions, linear layers and matrix products (nn::ScopedBf16Autocast,
// as predictor/learned's `precision: bf16` runs inference), with float32 weights, optimiser and
// loss. The schema reads and writes float32, bf16.
enum class TrainPrecision {
  kFloat32,  // "float32"
  kBf16,     // "bf16": CPUs with AVX-512 BF16 only (nn::Bf16Unavailable)
};

// Preprocessing of a frame into an Observation (Pipeline::Preprocess).
struct PreprocessOptions {
  int num_points = 12800;  // N sampled points (reference: 12 800)
  int seed = 0;            // sampling seed (reproducible runs)
  bool fill_holes = false; // [Ku2018] multi-scale hole filling first (the reference does it for YCB-Video only)
  NormalEstimator normals = NormalEstimator::kReference;  // reference | pcl | none
  int num_threads = 0;     // threads for normals and kNN; 0 = all hardware threads
  geometry::PyramidOptions pyramid;   // kNN pyramid for the point backbone (+ FFB6D fusion indices)
};

// The center-cluster mask filter of [FFB6D]/[DFTr] (see pipeline/mask_filter.h).
struct MaskFilterOptions {
  bool enabled = true;
  double radius_factor = 0.8;  // relabel only within radius_factor · object radius
};

// The `train:` section, read by `posevote train` (core/nn/trainer.h) and ignored by the
// pipeline itself. Loss as DFTr's released code (docs/references.md §2.4), optimiser and schedule as FFB6D
// (docs/references.md §3.10).
struct LossOptions {
  double seg_weight = 2.0;     // × focal loss on the segmentation
  double kp_weight = 1.0;      // × keypoint offset loss (summed over keypoints and batch)
  double ctr_weight = 1.0;     // × center offset loss
  double log_weight = 0.01;    // w of −w·log c, added per coordinate (so 3w per point)
  double focal_gamma = 2.0;    // γ of the focal loss
};
struct AugmentOptions {
  double color_jitter = 0.2;      // brightness/contrast/saturation jitter amplitude (ColorJitter 0.2)
  double hue_jitter = 0.05;       // hue shift, fraction of a turn
  double depth_noise_m = 0.002;   // σ of Gaussian noise on valid depth (m)
  double background_prob = 0.5;   // probability of replacing the background (label 0) colours
};
struct TrainOptions {
  int epochs = 25;
  int batch_size = 2;
  double base_lr = 1e-5;          // CyclicLR triangular lower bound
  double max_lr = 1e-3;           // upper bound
  int lr_cycles = 3;              // triangles over the whole run (step_size_up = steps / (2·cycles))
  double weight_decay = 0.0;
  double clip_grad_norm = 10.0;   // max global L2 norm of the gradients; 0 = no clipping
  int seed = 1;                   // shuffling, augmentation, sampling and torch's RNG
  int loader_threads = 2;         // background loader threads
  int prefetch = 4;               // batches prepared ahead
  double val_fraction = 0.1;      // held-out fraction of the frames (the last ones)
  int max_val_frames = 50;        // cap on validation frames per epoch
  // After each epoch, every BatchNorm layer's running statistics are recomputed as the plain
  // average over this many un-augmented training batches (precise BN); 0 = keep training's
  // exponential running averages, as the reference does.
  int bn_recalibration_batches = 0;
  // Data-parallel training (posevote train over a process group): every BatchNorm layer
  // normalises with the global batch's statistics, all-reduced over the ranks in its forward and
  // backward (torch.nn.SyncBatchNorm; nn/sync_batch_norm.h); false = each rank's own batch's.
  // No effect in one process.
  bool sync_batchnorm = false;
  // Targets of an object with symmetries from its canonical equivalent pose
  // (nn::ComputePointTargets); false = the raw ground-truth pose, as the reference does.
  bool canonical_symmetric_targets = false;
  TrainPrecision precision = TrainPrecision::kFloat32;
  LossOptions loss;
  AugmentOptions augment;
};

struct PipelineOptions {
  int posevote = 1;                       // config format version; required
  std::vector<std::string> plugin_path;   // extra plugin folders, relative to the config file
  PreprocessOptions preprocess;
  config::ComponentConfig predictor;      // required
  MaskFilterOptions mask_filter;
  InstanceOptions instances;              // several instances per object (pipeline/instances.h)
  config::ComponentConfig voter;          // required
  config::ComponentConfig solver{"solver/kabsch", {}, {}, {}};
  config::ComponentConfig refiner;        // optional (type empty = none)
  TrainOptions train;                     // only `posevote train` reads it
};

// The one schema of the top level (drives validation, dump-config and docs).
const config::OptionsSchema<PipelineOptions>& PipelineSchema();

struct LoadedConfig {
  std::string path;                // the file it came from ("" for a string config)
  config::ConfigNode resolved;     // every default filled (what dump-config prints)
  PipelineOptions options;
};

// Parses `path`, applies `overrides` ("a.b=value", in order), loads the plugin libraries on the
// search path (config plugin_path, POSEVOTE_PLUGIN_PATH, build tree, install prefix) into
// `registry` through `loader`, and validates. Every problem is appended to `diagnostics`
// (FILE:LINE:COL: error: path: message); returns nullopt if there was any error.
// Paths in the file: plugin_path entries and a relative predictor.params.weights are relative to
// the config file's folder (weights becomes absolute); a path given in an override is taken as
// written (relative to the working directory).
std::optional<LoadedConfig> LoadPipelineConfig(const std::string& path, const std::vector<std::string>& overrides,
                                               plugin::Loader& loader, plugin::Registry& registry,
                                               util::Diagnostics& diagnostics);

// The same for an already-parsed tree (`source_dir` resolves relative plugin paths and weights).
std::optional<LoadedConfig> LoadPipelineConfigTree(config::ConfigNode root, const std::string& source_dir,
                                                   const std::vector<std::string>& overrides,
                                                   plugin::Loader& loader, plugin::Registry& registry,
                                                   util::Diagnostics& diagnostics);

}  // namespace posevote::pipeline
