// `posevote synth`: a synthetic BOP dataset (pipeline/synthetic_dataset.h, docs/synth.md), and
// `posevote keypoints`: FPS keypoints of a PLY model (geometry/keypoints.h, io/keypoints.h).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "cli_util.h"
#include "commands.h"
#include "posevote/geometry/keypoints.h"
#include "posevote/geometry/mesh.h"
#include "posevote/io/keypoints.h"
#include "posevote/io/ply.h"
#include "posevote/pipeline/synthetic_dataset.h"

namespace posevote::apps {
namespace {

struct SynthArgs {
  std::string out;
  pipeline::SyntheticDatasetOptions options;
  std::string models;
};

int RunSynth(const SynthArgs& args) {
  pipeline::SyntheticDatasetOptions options = args.options;
  options.models_dir = args.models;
  std::cout << "posevote synth: " << options.num_scenes << " scene(s) × " << options.frames_per_scene << " frame(s), "
            << options.width << "×" << options.height << ", seed " << options.seed << " → " << args.out << "\n";
  const auto progress = [](const pipeline::SyntheticProgress& p) {
    std::cout << "  scene " << p.scene << "/" << p.num_scenes << ": " << p.frames_done << " frames, "
              << (p.seconds > 0 ? p.frames_done / p.seconds : 0.0) << " fps\n"
              << std::flush;
  };
  util::Result<pipeline::SyntheticDatasetSummary> summary =
      pipeline::GenerateSyntheticDataset(args.out, options, progress);
  if (!summary.ok()) {
    std::cerr << "error: " << summary.status().ToString() << "\n";
    return summary.status().code() == util::StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
  }
  std::cout << "wrote " << summary->num_frames << " frames, " << summary->num_objects << " objects, "
            << summary->num_instances << " instances (" << summary->num_occluded << " partly occluded) in "
            << summary->seconds << " s: " << summary->num_frames / summary->seconds << " fps\n";
  return kExitOk;
}

struct KeypointsArgs {
  std::string model;
  std::string out;
  int count = 8;
  double scale = 0.001;
  int obj_id = -1;  // -1: from the file name obj_NNNNNN.ply
};

// The id of a BOP model file name "obj_NNNNNN.ply" (any number of digits), or -1.
int ObjIdFromFileName(const std::filesystem::path& model) {
  const std::string stem = model.stem().string();
  if (!stem.starts_with("obj_") || stem.size() == 4 || stem.size() > 13) return -1;
  if (stem.find_first_not_of("0123456789", 4) != std::string::npos) return -1;
  return std::stoi(stem.substr(4));
}

int RunKeypoints(const KeypointsArgs& args) {
  io::PlyReadOptions read;
  read.scale = args.scale;
  util::Result<io::MeshData> mesh = io::ReadPly(args.model, read);
  if (!mesh.ok()) {
    std::cerr << "error: " << mesh.status().ToString() << "\n";
    return kExitFailure;
  }
  util::Result<Points3d> keypoints = geometry::SelectKeypoints(mesh->vertices, args.count);
  if (!keypoints.ok()) {
    std::cerr << "error: " << args.model << ": " << keypoints.status().ToString() << "\n";
    return kExitUsage;
  }
  const geometry::ModelInfo info = geometry::ComputeModelInfo(mesh->vertices);
  io::KeypointSet set;
  set.obj_id = args.obj_id >= 0 ? args.obj_id : ObjIdFromFileName(args.model);
  if (set.obj_id < 0) {
    set.obj_id = 0;
    std::cerr << "warning: " << args.model << ": the file name is not obj_NNNNNN.ply, so the object id is unknown; "
              << "wrote obj_id 0 (pass --obj-id N for the id the dataset's models_info.json gives it)\n";
  }
  set.center = info.center;
  set.keypoints = *keypoints;
  set.method = "fps";
  set.first = "center";
  const std::string out = args.out.empty() ? std::string(std::filesystem::path(args.model).replace_extension("").string() +
                                                          "_keypoints.json")
                                           : args.out;
  char line[160];
  std::cout << args.model << ": " << mesh->vertices.rows() << " vertices (metres = file units × " << args.scale << ")\n";
  std::snprintf(line, sizeof(line), "  diameter %.6f m, radius %.6f m\n", info.diameter, info.radius);
  std::cout << line;
  std::snprintf(line, sizeof(line), "  center      % .6f % .6f % .6f\n", info.center.x(), info.center.y(), info.center.z());
  std::cout << line;
  for (Eigen::Index i = 0; i < set.keypoints.rows(); ++i) {
    std::snprintf(line, sizeof(line), "  keypoint %2d % .6f % .6f % .6f\n", static_cast<int>(i), set.keypoints(i, 0),
                  set.keypoints(i, 1), set.keypoints(i, 2));
    std::cout << line;
  }
  const util::Status written = io::WriteKeypointsJson(out, set);
  if (!written.ok()) {
    std::cerr << "error: " << written.ToString() << "\n";
    return kExitFailure;
  }
  std::cout << "wrote " << out << "\n";
  return kExitOk;
}

}  // namespace

void AddSynthCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<SynthArgs>();
  pipeline::SyntheticDatasetOptions& o = args->options;
  CLI::App* cmd = app.add_subcommand("synth", "write a synthetic BOP dataset (textured objects, simulated RGB-D sensor)");
  cmd->add_option("--out", args->out, "dataset root folder")->required();
  cmd->add_option("--scenes", o.num_scenes, "number of scenes")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--frames", o.frames_per_scene, "frames per scene")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--seed", o.seed, "random seed (same seed: byte-identical files)")->capture_default_str();
  cmd->add_option("--models", args->models, "folder of extra PLY models (mm) added to the built-in objects");
  cmd->add_option("--width", o.width, "image width (intrinsics scale with it)")->capture_default_str();
  cmd->add_option("--height", o.height, "image height")->capture_default_str();
  cmd->add_option("--min-objects", o.min_objects, "objects per scene, at least")->capture_default_str();
  cmd->add_option("--max-objects", o.max_objects, "objects per scene, at most")->capture_default_str();
  cmd->add_option("--threads", o.num_threads, "renderer threads (output does not depend on it)")->capture_default_str();
  cmd->callback([args, exit_code] { *exit_code = RunSynth(*args); });
}

void AddKeypointsCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<KeypointsArgs>();
  CLI::App* cmd = app.add_subcommand("keypoints", "FPS keypoints (+ center, radius, diameter) of a PLY model");
  cmd->add_option("model", args->model, "MODEL.ply")->required();
  cmd->add_option("--out", args->out, "keypoint JSON file (default: MODEL_keypoints.json)");
  cmd->add_option("--count", args->count, "number of keypoints")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--scale", args->scale, "metres per PLY unit (0.001 for BOP models in mm)")->capture_default_str();
  cmd->add_option("--obj-id", args->obj_id, "the object id written to the file (default: from the name obj_NNNNNN.ply)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([args, exit_code] { *exit_code = RunKeypoints(*args); });
}

}  // namespace posevote::apps
