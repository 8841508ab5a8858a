#include "posevote/pipeline/config.h"

#include <filesystem>

#include "posevote/util/strings.h"

namespace posevote::pipeline {

namespace {
config::OptionsSchema<geometry::PyramidOptions> MakePyramidSchema() {
  using geometry::PyramidOptions;
  config::OptionsSchema<PyramidOptions> s;
  s.Add("levels", &PyramidOptions::num_levels).Range(0, 8).Help("RandLA-Net levels; 0 = no pyramid");
  s.Add("neighbours", &PyramidOptions::num_neighbours).Range(1, 64).Help("k nearest neighbours per level");
  s.Add("sub_sampling_ratio", &PyramidOptions::sub_sampling_ratio).Range(2, 64).Help("N_{l+1} = N_l / ratio");
  s.Add("leaf_size", &PyramidOptions::leaf_size).Range(1, 256).Help("kd-tree leaf size (speed only)");
  s.Add("fusion_indices", &PyramidOptions::fusion_indices).Help("also the FFB6D point/pixel fusion indices");
  s.Add("encoder_strides", &PyramidOptions::encoder_strides).Range(1, 64).Help("pixel stride per encoder stage");
  s.Add("decoder_strides", &PyramidOptions::decoder_strides).Range(1, 64).Help("pixel stride per decoder stage");
  s.Add("fusion_neighbours", &PyramidOptions::fusion_neighbours).Range(1, 64).Help("nearest pixels per point");
  return s;
}
config::OptionsSchema<PreprocessOptions> MakePreprocessSchema() {
  config::OptionsSchema<PreprocessOptions> s;
  s.Add("num_points", &PreprocessOptions::num_points).Range(1, 1 << 22).Help("points sampled from valid depth pixels");
  s.Add("seed", &PreprocessOptions::seed).Min(0).Help("seed of the point sampling");
  s.Add("fill_holes", &PreprocessOptions::fill_holes).Help("Ku et al. 2018 multi-scale depth hole filling");
  s.Add("normals", &PreprocessOptions::normals)
      .Choices({{"reference", NormalEstimator::kReference},
                {"pcl", NormalEstimator::kPcl},
                {"none", NormalEstimator::kNone}})
      .Help("normal estimator: normalSpeed port, PCL integral image, or none");
  s.Add("num_threads", &PreprocessOptions::num_threads).Range(0, 256).Help("threads; 0 = all hardware threads");
  s.AddNested("pyramid", &PreprocessOptions::pyramid, MakePyramidSchema()).Help("kNN pyramid of the point backbone");
  return s;
}
config::OptionsSchema<MaskFilterOptions> MakeMaskFilterSchema() {
  config::OptionsSchema<MaskFilterOptions> s;
  s.Add("enabled", &MaskFilterOptions::enabled).Help("relabel points by their voted object center [FFB6D]");
  s.Add("radius_factor", &MaskFilterOptions::radius_factor)
      .Range(0.0, 10.0)
      .Help("relabel only if the voted center is within this factor of the object radius");
  return s;
}
config::OptionsSchema<InstanceOptions> MakeInstanceSchema() {
  config::OptionsSchema<InstanceOptions> s;
  s.Add("max", &InstanceOptions::max)
      .Range(1, 1000)
      .Help("instances per object and frame, separated by MeanShift on the center votes; 1 = one per class");
  s.Add("bandwidth_rel", &InstanceOptions::bandwidth_rel)
      .Range(1e-3, 10.0)
      .Help("MeanShift bandwidth as a fraction of the object's diameter");
  s.Add("min_points", &InstanceOptions::min_points).Range(1, 1 << 22).Help("points a cluster needs to be an instance");
  return s;
}
config::OptionsSchema<LossOptions> MakeLossSchema() {
  config::OptionsSchema<LossOptions> s;
  s.Add("seg_weight", &LossOptions::seg_weight).Min(0).Help("weight of the segmentation focal loss");
  s.Add("kp_weight", &LossOptions::kp_weight).Min(0).Help("weight of the keypoint offset loss");
  s.Add("ctr_weight", &LossOptions::ctr_weight).Min(0).Help("weight of the center offset loss");
  s.Add("log_weight", &LossOptions::log_weight).Min(0).Help("w of -w log c, per coordinate");
  s.Add("focal_gamma", &LossOptions::focal_gamma).Min(0).Help("focal loss gamma");
  return s;
}
config::OptionsSchema<AugmentOptions> MakeAugmentSchema() {
  config::OptionsSchema<AugmentOptions> s;
  s.Add("color_jitter", &AugmentOptions::color_jitter).Range(0, 1).Help("brightness/contrast/saturation amplitude");
  s.Add("hue_jitter", &AugmentOptions::hue_jitter).Range(0, 0.5).Help("hue shift, fraction of a turn");
  s.Add("depth_noise_m", &AugmentOptions::depth_noise_m).Unit("m").Range(0, 0.1).Help("sigma of depth noise");
  s.Add("background_prob", &AugmentOptions::background_prob).Range(0, 1).Help("chance of a random background");
  return s;
}
config::OptionsSchema<TrainOptions> MakeTrainSchema() {
  config::OptionsSchema<TrainOptions> s;
  s.Add("epochs", &TrainOptions::epochs).Range(1, 100000).Help("epochs (posevote train --epochs overrides)");
  s.Add("batch_size", &TrainOptions::batch_size).Range(1, 1024).Help("frames per step");
  s.Add("base_lr", &TrainOptions::base_lr).Min(0).Help("cyclic learning rate, lower bound");
  s.Add("max_lr", &TrainOptions::max_lr).Min(0).Help("cyclic learning rate, upper bound");
  s.Add("lr_cycles", &TrainOptions::lr_cycles).Range(1, 1000).Help("triangular cycles over the run");
  s.Add("weight_decay", &TrainOptions::weight_decay).Min(0).Help("Adam weight decay");
  s.Add("clip_grad_norm", &TrainOptions::clip_grad_norm).Min(0).Help("max gradient L2 norm; 0 = off");
  s.Add("seed", &TrainOptions::seed).Min(0).Help("seed of shuffling, augmentation and initialisation");
  s.Add("loader_threads", &TrainOptions::loader_threads).Range(1, 64).Help("background loader threads");
  s.Add("prefetch", &TrainOptions::prefetch).Range(1, 64).Help("batches prepared ahead");
  s.Add("val_fraction", &TrainOptions::val_fraction).Range(0, 0.9).Help("frames held out for validation");
  s.Add("max_val_frames", &TrainOptions::max_val_frames).Range(0, 100000).Help("validation frames per epoch (cap)");
  s.Add("bn_recalibration_batches", &TrainOptions::bn_recalibration_batches)
      .Range(0, 100000)
      .Help("after each epoch, recompute BatchNorm statistics over this many un-augmented training batches (0 = off)");
  s.Add("sync_batchnorm", &TrainOptions::sync_batchnorm)
      .Help("with several processes: BatchNorm statistics of the global batch, all-reduced over the ranks (false = each rank's own)");
  s.Add("canonical_symmetric_targets", &TrainOptions::canonical_symmetric_targets)
      .Help("offset targets of a symmetric object from its canonical equivalent pose (false = the raw pose, as the reference)");
  s.Add("precision", &TrainOptions::precision)
      .Choices({{"float32", TrainPrecision::kFloat32}, {"bf16", TrainPrecision::kBf16}})
      .Help("forward and backward in float32, or under bfloat16 autocast (CPUs with AVX-512 BF16; float32 weights and loss)");
  s.AddNested("loss", &TrainOptions::loss, MakeLossSchema()).Help("loss weights (DFTr of_l1_loss + focal)");
  s.AddNested("augment", &TrainOptions::augment, MakeAugmentSchema()).Help("training augmentation");
  return s;
}
config::OptionsSchema<PipelineOptions> MakePipelineSchema() {
  config::OptionsSchema<PipelineOptions> s;
  s.Add("posevote", &PipelineOptions::posevote).Range(1, 1).Required().Help("config format version (1)");
  s.Add("plugin_path", &PipelineOptions::plugin_path).Help("extra plugin folders, searched first");
  s.AddNested("preprocess", &PipelineOptions::preprocess, MakePreprocessSchema()).Help("frame preprocessing");
  s.Add("predictor", &PipelineOptions::predictor).Kind("predictor").Required().Help("field predictor");
  s.AddNested("mask_filter", &PipelineOptions::mask_filter, MakeMaskFilterSchema()).Help("center-cluster mask filter");
  s.AddNested("instances", &PipelineOptions::instances, MakeInstanceSchema())
      .Help("several instances of one object: MeanShift on the per-point center votes [PVN3D]");
  s.Add("voter", &PipelineOptions::voter).Kind("voter").Required().Help("keypoint voter");
  s.Add("solver", &PipelineOptions::solver).Kind("solver").Help("pose solver");
  s.Add("refiner", &PipelineOptions::refiner).Kind("refiner").Help("optional pose refiner");
  s.AddNested("train", &PipelineOptions::train, MakeTrainSchema()).Help("training (posevote train only)");
  return s;
}

// plugin_path as written, before validation (it must be known to load the plugins that the
// rest of the config is validated against). Malformed entries are reported by Resolve later.
std::vector<std::string> RawPluginPath(const config::ConfigNode& root, const std::string& source_dir) {
  std::vector<std::string> folders;
  const config::ConfigNode* node = root.Find("plugin_path");
  if (node == nullptr || !node->is_sequence()) return folders;
  for (const config::ConfigNode& item : node->items()) {
    if (!item.is_scalar()) continue;
    std::filesystem::path p(item.scalar());
    if (p.is_relative() && !source_dir.empty()) p = std::filesystem::path(source_dir) / p;
    // The loader takes only absolute folders (docs/plugins.md): a config's folder may be relative
    // to the working directory.
    if (p.is_relative() && !source_dir.empty()) p = std::filesystem::absolute(p);
    folders.push_back(p.lexically_normal().string());
  }
  return folders;
}
// predictor.params.weights as written in the file: a relative path is relative to the config
// file's folder (as plugin_path), so a shipped config finds its shipped weights from any working
// directory. Done before the overrides: a path given with --set stays relative to the caller's
// working directory.
void ResolveWeightsPath(config::ConfigNode& root, const std::string& source_dir) {
  if (source_dir.empty()) return;
  config::ConfigNode* predictor = root.FindMutable("predictor");
  config::ConfigNode* params = predictor != nullptr && predictor->is_map() ? predictor->FindMutable("params") : nullptr;
  config::ConfigNode* weights = params != nullptr && params->is_map() ? params->FindMutable("weights") : nullptr;
  if (weights == nullptr || !weights->is_scalar() || weights->scalar().empty()) return;
  const std::filesystem::path p(weights->scalar());
  if (!p.is_relative()) return;
  *weights = config::ConfigNode::Scalar(std::filesystem::absolute(std::filesystem::path(source_dir) / p).lexically_normal().string(),
                                        weights->mark(), true);
}
}  // namespace

const config::OptionsSchema<PipelineOptions>& PipelineSchema() {
  static const config::OptionsSchema<PipelineOptions> schema = MakePipelineSchema();
  return schema;
}

std::optional<LoadedConfig> LoadPipelineConfigTree(config::ConfigNode root, const std::string& source_dir,
                                                   const std::vector<std::string>& overrides,
                                                   plugin::Loader& loader, plugin::Registry& registry,
                                                   util::Diagnostics& diagnostics) {
  const std::string file = root.mark().file;
  if (!root.is_map()) {
    diagnostics.Error(root.mark(), "", "the top level of a pipeline config must be a map, got a " +
                                           std::string(config::ConfigNode::TypeName(root.type())));
    return std::nullopt;
  }
  ResolveWeightsPath(root, source_dir);
  for (std::size_t i = 0; i < overrides.size(); ++i) {
    config::ApplyOverride(root, overrides[i], static_cast<int>(i) + 1, diagnostics);
  }
  if (diagnostics.has_errors()) return std::nullopt;

  const util::Status loaded = loader.LoadFolders(plugin::PluginSearchPath(RawPluginPath(root, source_dir)), registry);
  if (!loaded.ok()) {
    for (const std::string& line : util::Split(loaded.message(), '\n')) {
      if (!line.empty()) diagnostics.Error(util::SourceMark{file, 0, 0}, "plugin_path", line);
    }
  }

  LoadedConfig out;
  out.path = file;
  out.resolved = PipelineSchema().schema().Resolve(root, "", &registry, diagnostics);
  if (diagnostics.has_errors()) return std::nullopt;
  out.options = PipelineSchema().Read(out.resolved);
  return out;
}

std::optional<LoadedConfig> LoadPipelineConfig(const std::string& path, const std::vector<std::string>& overrides,
                                               plugin::Loader& loader, plugin::Registry& registry,
                                               util::Diagnostics& diagnostics) {
  std::optional<config::ConfigNode> root = config::ParseYamlFile(path, diagnostics);
  if (!root) return std::nullopt;
  const std::string dir = std::filesystem::path(path).parent_path().string();
  return LoadPipelineConfigTree(std::move(*root), dir, overrides, loader, registry, diagnostics);
}

}  // namespace posevote::pipeline
