// `posevote model check MODEL.ply`: the model sanity check (io/model_check.h), and
// `posevote dataset add-object DATASET MODEL.ply`: a user's mesh into a BOP dataset
// (io/dataset_objects.h). docs/datasets.md.
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "cli_util.h"
#include "commands.h"
#include "posevote/io/dataset_objects.h"
#include "posevote/io/model_check.h"

namespace posevote::apps {
namespace {

struct ModelCheckArgs {
  std::string model;
  io::ModelCheckOptions check;
};

int RunModelCheck(const ModelCheckArgs& args) {
  int exit_code = kExitOk;
  ReadCheckedModelOrReport(args.model, args.check, &exit_code);
  return exit_code;
}

struct AddObjectArgs {
  std::string dataset;
  std::string model;
  io::ModelCheckOptions check;
  io::AddObjectOptions add;
};

int RunAddObject(const AddObjectArgs& args) {
  int exit_code = kExitOk;
  std::optional<io::CheckedModel> model = ReadCheckedModelOrReport(args.model, args.check, &exit_code);
  if (!model) return exit_code;
  util::Result<cv::Mat> texture = io::ReadModelTexture(args.model, model->mesh);
  if (!texture.ok()) {
    std::cerr << "error: " << texture.status().ToString() << "\n";
    return kExitFailure;
  }
  util::Result<io::AddObjectSummary> added = io::AddObjectToDataset(args.dataset, *model, *texture, args.add);
  if (!added.ok()) {
    std::cerr << "error: " << added.status().ToString() << "\n";
    const util::StatusCode code = added.status().code();
    // A taken id (--replace), a bad --symmetry or --obj-id: usage. The dataset's files, its lock: the work.
    return code == util::StatusCode::kAlreadyExists || code == util::StatusCode::kInvalidArgument ? kExitUsage
                                                                                                  : kExitFailure;
  }
  const io::BopModelInfo& info = added->info;
  std::cout << (added->replaced ? "replaced" : "added") << " object " << added->obj_id << " in " << args.dataset
            << ": models/obj_" << io::BopId(added->obj_id) << ".ply (mm), its keypoints ("
            << args.add.num_keypoints << " FPS + center), models_info.json"
            << (added->eval_models ? ", models_eval/" : " (no models_eval/: the dataset has none)") << ", "
            << io::kDatasetObjectsFile << "; diameter " << info.diameter_m * 1000 << " mm, "
            << info.symmetries_discrete.size() << " discrete and " << info.symmetries_continuous.size()
            << " continuous symmetries\n";
  return kExitOk;
}

}  // namespace

void AddModelCommands(CLI::App& app, int* exit_code) {
  CLI::App* model = app.add_subcommand("model", "object models (PLY)");
  model->require_subcommand(1);
  auto check_args = std::make_shared<ModelCheckArgs>();
  CLI::App* check = model->add_subcommand(
      "check", "units, origin, normals and degenerate faces of a PLY model (exit 1: the model is refused)");
  check->add_option("model", check_args->model, "MODEL.ply")->required()->check(CLI::ExistingFile);
  AddModelCheckOptions(check, &check_args->check, /*center=*/true);
  check->callback([check_args, exit_code] { *exit_code = RunModelCheck(*check_args); });

  CLI::App* dataset = app.add_subcommand("dataset", "BOP datasets");
  dataset->require_subcommand(1);
  auto add_args = std::make_shared<AddObjectArgs>();
  CLI::App* add = dataset->add_subcommand(
      "add-object", "put a PLY model into a BOP dataset: models/, models_eval/, models_info.json, keypoints");
  add->add_option("dataset", add_args->dataset, "DATASET root folder")->required()->check(CLI::ExistingDirectory);
  add->add_option("model", add_args->model, "MODEL.ply")->required()->check(CLI::ExistingFile);
  AddModelCheckOptions(add, &add_args->check, /*center=*/true);
  add->add_option("--obj-id", add_args->add.obj_id,
                  "the object id (default: from the name obj_NNNNNN.ply, else the largest id + 1)")
      ->check(CLI::Range(1, 999999));
  add->add_flag("--replace", add_args->add.replace, "replace an object the dataset already has");
  add->add_option("--symmetry", add_args->add.symmetries,
                  "continuous:AXIS or discrete:AXISDEG (AXIS x, y, z or a,b,c), repeatable; e.g. continuous:z, "
                  "discrete:x180")
      ->allow_extra_args(false);  // one spec per --symmetry: DATASET and MODEL stay positional
  add->add_option("--keypoints", add_args->add.num_keypoints, "FPS keypoints")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  add->add_option("--name", add_args->add.name, "the name in posevote_objects.json (default: the file's stem)");
  add->callback([add_args, exit_code] { *exit_code = RunAddObject(*add_args); });
}

}  // namespace posevote::apps
