// `posevote synth`: a synthetic BOP dataset (synth/dataset.h, docs/synth.md), and
// `posevote keypoints`: FPS keypoints of a PLY model (geometry/keypoints.h, io/keypoints.h).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include "cli_util.h"
#include "commands.h"
#include "posevote/geometry/keypoints.h"
#include "posevote/geometry/mesh.h"
#include "posevote/io/dataset_objects.h"
#include "posevote/io/keypoints.h"
#include "posevote/io/ply.h"
#include "posevote/synth/dataset.h"

namespace posevote::apps {
namespace {

struct SynthArgs {
  std::string out;
  synth::SyntheticDatasetOptions options;
  std::string models;
  io::ModelCheckOptions models_check;  // --scale, --center for the --models files
  bool overwrite = false, resume = false;
};

int RunSynth(const SynthArgs& args) {
  synth::SyntheticDatasetOptions options = args.options;
  options.models_dir = args.models;
  options.models_scale = args.models_check.scale;
  options.models_scale_given = args.models_check.scale_given;
  options.models_center = args.models_check.center;
  options.warning = [](const std::string& warning) { std::cerr << "warning: " << warning << "\n"; };
  options.output = args.overwrite ? synth::SyntheticOutputMode::kOverwrite
                   : args.resume  ? synth::SyntheticOutputMode::kResume
                                  : synth::SyntheticOutputMode::kNew;
  std::cout << "posevote synth: " << options.num_scenes << " scene(s) × " << options.frames_per_scene << " frame(s), "
            << options.width << "×" << options.height << ", seed " << options.seed << " → " << args.out << "\n";
  const auto progress = [](const synth::SyntheticProgress& p) {
    std::cout << "  scene " << p.scene << "/" << p.num_scenes << ": " << p.frames_done << " frames, "
              << (p.seconds > 0 ? p.frames_done / p.seconds : 0.0) << " fps\n"
              << std::flush;
  };
  util::Result<synth::SyntheticDatasetSummary> summary =
      synth::GenerateSyntheticDataset(args.out, options, progress);
  if (!summary.ok()) {
    std::cerr << "error: " << summary.status().ToString() << "\n";
    // Options, or an --out that needs --overwrite / --resume: usage. A busy folder (another
    // writer's lock), a model that cannot be read, a write that failed: the work failed.
    const util::StatusCode code = summary.status().code();
    return code == util::StatusCode::kInvalidArgument || code == util::StatusCode::kAlreadyExists ? kExitUsage
                                                                                                  : kExitFailure;
  }
  if (summary->scenes_kept > 0) {
    std::cout << "kept " << summary->scenes_kept << " scene(s) an earlier run finished"
              << (summary->num_frames == 0 ? " (the dataset was complete)" : "") << "\n";
  }
  std::cout << "wrote " << summary->num_frames << " frames, " << summary->num_objects << " objects, "
            << summary->num_instances << " instances (" << summary->num_occluded << " partly occluded) in "
            << summary->seconds << " s: " << (summary->seconds > 0 ? summary->num_frames / summary->seconds : 0.0)
            << " fps\n";
  return kExitOk;
}

struct KeypointsArgs {
  std::string model;
  std::string out;
  int count = 8;
  io::ModelCheckOptions check;  // --scale: metres per file unit (0.001 by default)
  int obj_id = -1;              // -1: from the file name obj_NNNNNN.ply
};

int RunKeypoints(const KeypointsArgs& args) {
  int exit_code = kExitOk;
  const std::optional<io::CheckedModel> mesh = ReadCheckedModelOrReport(args.model, args.check, &exit_code);
  if (!mesh) return exit_code;
  util::Result<Points3d> keypoints = geometry::SelectKeypoints(mesh->mesh.vertices, args.count);
  if (!keypoints.ok()) {
    std::cerr << "error: " << args.model << ": " << keypoints.status().ToString() << "\n";
    return kExitUsage;
  }
  io::KeypointSet set;
  set.obj_id = args.obj_id >= 0 ? args.obj_id : io::ObjIdFromModelFileName(args.model);
  if (set.obj_id < 0) {
    set.obj_id = 0;
    std::cerr << "warning: " << args.model << ": the file name is not obj_NNNNNN.ply, so the object id is unknown; "
              << "wrote obj_id 0 (pass --obj-id N for the id the dataset's models_info.json gives it)\n";
  }
  set.center = geometry::BoundingBoxCenter(mesh->mesh.vertices);
  set.keypoints = *keypoints;
  set.method = "fps";
  set.first = "center";
  const std::string out = args.out.empty() ? std::string(std::filesystem::path(args.model).replace_extension("").string() +
                                                          "_keypoints.json")
                                           : args.out;
  char line[160];
  std::snprintf(line, sizeof(line), "  center      % .6f % .6f % .6f m\n", set.center.x(), set.center.y(), set.center.z());
  std::cout << line;
  for (Eigen::Index i = 0; i < set.keypoints.rows(); ++i) {
    std::snprintf(line, sizeof(line), "  keypoint %2d % .6f % .6f % .6f m\n", static_cast<int>(i), set.keypoints(i, 0),
                  set.keypoints(i, 1), set.keypoints(i, 2));
    std::cout << line;
  }
  const util::Status written = io::WriteKeypointsJson(out, set);
  if (!written.ok()) {
    std::cerr << "error: " << written.ToString() << "\n";
    return kExitFailure;
  }
  std::cout << "wrote " << out << " (obj_id " << set.obj_id << ")\n";
  return kExitOk;
}

}  // namespace

void AddSynthCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<SynthArgs>();
  synth::SyntheticDatasetOptions& o = args->options;
  CLI::App* cmd = app.add_subcommand("synth", "write a synthetic BOP dataset (textured objects, simulated RGB-D sensor)");
  cmd->add_option("--out", args->out, "dataset root folder")->required();
  cmd->add_option("--scenes", o.num_scenes, "number of scenes")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--frames", o.frames_per_scene, "frames per scene")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--seed", o.seed, "random seed (same seed: byte-identical files)")->capture_default_str();
  cmd->add_option("--models", args->models, "folder of PLY models added to the built-in objects (ids: obj_NNNNNN.ply's N, else from 7; "
                  "each through the model check: docs/datasets.md)")
      ->check(CLI::ExistingDirectory);
  AddModelCheckOptions(cmd, &args->models_check, /*center=*/true);  // of the --models files
  cmd->add_option("--width", o.width, "image width (intrinsics scale with it)")->capture_default_str();
  cmd->add_option("--height", o.height, "image height")->capture_default_str();
  cmd->add_option("--objects", o.objects,
                  "object ids, comma-separated: exactly these objects, each in every scene unless --max-objects "
                  "(default: all)")
      ->delimiter(',')
      ->check(CLI::Range(1, 999999));
  cmd->add_flag_function("--no-builtin", [args](std::int64_t) { args->options.builtin = false; },
                "leave out the six built-in objects (ids 1-6): only the --models files");
  cmd->add_option_function<int>(
         "--min-objects",
         [args](int n) {
           args->options.min_objects = n;
           args->options.min_objects_given = true;
         },
         "objects per scene, at least (default 3; with --objects: all of them)");
  cmd->add_option_function<int>(
         "--max-objects",
         [args](int n) {
           args->options.max_objects = n;
           args->options.max_objects_given = true;
         },
         "objects per scene, at most (default 6; with --objects: all of them)");
  cmd->add_option("--instances", o.instances,
                  "copies of each object in a scene (placed apart, each its own scene_gt entry and masks)")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  cmd->add_option("--threads", o.num_threads, "renderer threads (output does not depend on it)")->capture_default_str();
  CLI::Option* overwrite =
      cmd->add_flag("--overwrite", args->overwrite,
                    "replace what synth writes in a non-empty --out (posevote_dataset.json, camera.json, models/, "
                    "models_eval/, posevote_objects.json, test/, test_targets_bop19.json)");
  cmd->add_flag("--resume", args->resume,
                "finish the interrupted synth run of --out (its posevote_dataset.json; the same arguments)")
      ->excludes(overwrite);
  cmd->callback([args, exit_code] { *exit_code = RunSynth(*args); });
}

void AddKeypointsCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<KeypointsArgs>();
  CLI::App* cmd = app.add_subcommand("keypoints", "FPS keypoints (+ center, radius, diameter) of a PLY model");
  cmd->add_option("model", args->model, "MODEL.ply")->required()->check(CLI::ExistingFile);
  cmd->add_option("--out", args->out, "keypoint JSON file (default: MODEL_keypoints.json)");
  cmd->add_option("--count", args->count, "number of keypoints")->capture_default_str()->check(CLI::Range(1, 100000));
  AddModelCheckOptions(cmd, &args->check, /*center=*/false);  // keypoints are of the file's frame
  cmd->add_option("--obj-id", args->obj_id, "the object id written to the file (default: from the name obj_NNNNNN.ply)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([args, exit_code] { *exit_code = RunKeypoints(*args); });
}

}  // namespace posevote::apps
