// run: a pipeline config on RGB-D input.
//
//   posevote run --config FILE --rgb IMG --depth IMG --camera FILE [--objects DIR] [--depth-scale S]
//                [--out DIR] [--json FILE]
//     one frame → poses as JSON (stdout, or --json FILE), per-stage timings, and with --out an
//     overlay PNG (posed model points, axes, voted keypoints).
//   posevote run --config FILE --dataset ROOT [--split test] [--max-frames N] [--compare-voter KEY]
//                [--fail-fast] [--vsd] [--out DIR] [--json FILE]
//     the same command as `eval --config` (RunSplitEval, apps/experiment.h; kept so that scripts
//     keep working): every image of a BOP split through the pipeline, scored by the one scorer
//     (eval::EvaluateBopResults), with VSD off unless --vsd. --compare-voter re-votes the same
//     fields with a second voter: the paper's voting ablation from one forward pass.
//
// Units: the camera file is a BOP camera.json (pixels; depth_scale in mm per depth unit); the
// depth image is 16-bit, depth (m) = value × depth_scale / 1000; poses are written as BOP
// cam_R_m2c (row-major) and cam_t_m2c (mm), plus the voted keypoints in the camera frame (m).
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli_util.h"
#include "commands.h"
#include "experiment.h"
#include "overlay.h"
#include "posevote/io/bop.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/util/progress.h"
#include "posevote/util/timer.h"

namespace posevote::apps {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct RunArgs {
  std::string config;
  std::string rgb, depth, camera, objects;
  double depth_scale = 0;  // 0: the camera file's, else 1
  std::string dataset, split = "test";
  bool split_given = false;  // --split was on the command line (it overrides a preset)
  std::string preset;        // --preset (SplitEvalArgs::preset)
  int max_frames = 0;  // 0: all
  std::string compare_voter;
  bool fail_fast = false;
  bool vsd = false;  // --dataset: VSD is slow (two renderings per pair); eval computes it by default
  int keypoints = 8;
  std::string out, json_path;
  std::vector<std::string> overrides;
};

json PoseJson(const pipeline::PoseEstimate& p, const pipeline::ObjectSet& objects) {
  json j;
  j["obj_id"] = p.obj_id;
  auto model = objects.find(p.obj_id);
  j["name"] = model != objects.end() ? model->second.name : "";
  j["ok"] = p.status.ok();
  j["status"] = p.status.ok() ? "ok" : p.status.ToString();
  j["score"] = p.score;
  std::vector<double> r, t;
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) r.push_back(p.cam_from_obj.rotation(row, col));
    t.push_back(1e3 * p.cam_from_obj.translation[row]);
  }
  j["cam_R_m2c"] = r;
  j["cam_t_m2c"] = t;
  json kps = json::array();
  for (int f = 0; f < p.keypoints.positions.rows(); ++f) {
    kps.push_back({p.keypoints.positions(f, 0), p.keypoints.positions(f, 1), p.keypoints.positions(f, 2)});
  }
  j["keypoints_m"] = kps;
  json timings = json::object();
  for (const auto& [stage, ms] : p.timings.stages_ms) timings[stage] = ms;
  j["timings_ms"] = timings;
  return j;
}

bool WriteJson(const json& j, const std::string& path) {
  if (path.empty() || path == "-") {
    std::cout << j.dump(2) << "\n";
    return true;
  }
  std::ofstream os(path);
  os << j.dump(2) << "\n";
  if (!os) {
    std::cerr << "error: " << path << ": cannot write the JSON file\n";
    return false;
  }
  return true;
}

// --- one frame ------------------------------------------------------------------------------

util::Result<pipeline::Frame> ReadFrame(const RunArgs& args) {
  auto camera = io::ReadBopCamera(args.camera);
  if (!camera.ok()) return camera.status();
  pipeline::Frame frame;
  frame.camera = camera.value().intrinsics;
  frame.frame_id = fs::path(args.rgb).stem().string();
  const double depth_scale = args.depth_scale > 0 ? args.depth_scale : camera.value().depth_scale.value_or(1.0);
  // Headers checked against the camera before anything is decoded.
  util::Result<cv::Mat> bgr = io::ReadCameraImage(args.rgb, cv::IMREAD_COLOR, frame.camera.width, frame.camera.height,
                                                  args.camera);
  if (!bgr.ok()) return util::Status(bgr.status().code(), "--rgb: " + bgr.status().message());
  cv::cvtColor(*bgr, frame.rgb, cv::COLOR_BGR2RGB);
  util::Result<cv::Mat> depth = io::ReadCameraImage(args.depth, cv::IMREAD_ANYDEPTH, frame.camera.width,
                                                    frame.camera.height, args.camera);
  if (!depth.ok()) return util::Status(depth.status().code(), "--depth: " + depth.status().message());
  const cv::Mat& raw = *depth;
  if (raw.type() != CV_16UC1) {
    return util::InvalidArgument(args.depth + ": --depth: expected a 16-bit single-channel image (BOP depth), got " +
                                 std::to_string(raw.channels()) + " channel(s) of " +
                                 std::to_string(raw.elemSize1() * 8) + "-bit");
  }
  frame.depth = io::DepthToMetres(raw, depth_scale);
  if (frame.rgb.size() != frame.depth.size()) {
    return util::InvalidArgument(args.rgb + " is " + std::to_string(frame.rgb.cols) + "×" + std::to_string(frame.rgb.rows) +
                                 ", " + args.depth + " is " + std::to_string(frame.depth.cols) + "×" +
                                 std::to_string(frame.depth.rows) + ": the images must have the same size");
  }
  if (frame.camera.width != frame.rgb.cols || frame.camera.height != frame.rgb.rows) {
    return util::InvalidArgument(args.camera + ": width/height: the camera is " + std::to_string(frame.camera.width) +
                                 "×" + std::to_string(frame.camera.height) + ", the images are " +
                                 std::to_string(frame.rgb.cols) + "×" + std::to_string(frame.rgb.rows));
  }
  return frame;
}

int RunFrame(const RunArgs& args) {
  auto pipeline = ComposePipelineOrReport(args.config, args.overrides);
  if (pipeline == nullptr) return kExitUsage;
  auto frame = ReadFrame(args);
  if (!frame.ok()) {
    std::cerr << "error: " << frame.status().message() << "\n";
    return kExitFailure;
  }
  const std::string objects_dir = !args.objects.empty() ? args.objects : (fs::path(args.camera).parent_path() / "models").string();
  std::vector<io::ModelReport> model_reports;
  auto objects = pipeline::LoadObjectModels(objects_dir, args.keypoints, &model_reports);
  if (!objects.ok()) {
    std::cerr << "error: --objects: " << objects.status().message() << "\n";
    return kExitFailure;
  }
  PrintModelWarnings(model_reports);
  if (const std::string warning = pipeline::UnknownObjectsWarning(pipeline->options(), objects.value()); !warning.empty()) {
    std::cerr << "warning: " << warning << "\n";
  }
  util::Stopwatch watch;
  auto result = pipeline->Run(frame.value(), objects.value());
  const double total_ms = watch.ElapsedMs();
  if (!result.ok()) {
    std::cerr << "error: " << args.rgb << ": " << result.status().ToString() << "\n";
    return kExitFailure;
  }
  json j;
  j["config"] = args.config;
  j["rgb"] = args.rgb;
  j["depth"] = args.depth;
  json poses = json::array();
  for (const auto& p : result.value().poses) poses.push_back(PoseJson(p, objects.value()));
  j["poses"] = poses;
  json timings = json::object();
  for (const auto& [stage, ms] : result.value().timings.stages_ms) timings[stage] = ms;
  timings["total"] = total_ms;
  j["timings_ms"] = timings;
  if (!args.out.empty()) {
    fs::create_directories(args.out);
    const std::string image = (fs::path(args.out) / "overlay.png").string();
    if (util::Status s = WritePng(image, DrawOverlay(frame.value(), result.value().poses, std::vector<OverlayMark>{},
                                                     objects.value(), "posevote run: " + fs::path(args.rgb).filename().string()));
        !s.ok()) {
      std::cerr << "error: " << s.message() << "\n";
      return kExitFailure;
    }
    j["overlay"] = image;
  }
  if (!WriteJson(j, args.json_path)) return kExitFailure;
  if (!args.json_path.empty() && args.json_path != "-") {
    std::vector<std::vector<std::string>> rows;
    for (const auto& p : result.value().poses) {
      rows.push_back({std::to_string(p.obj_id), p.status.ok() ? "ok" : p.status.ToString(), Fixed(p.score, 3),
                      Fixed(1e3 * p.cam_from_obj.translation.x(), 1) + " " + Fixed(1e3 * p.cam_from_obj.translation.y(), 1) +
                          " " + Fixed(1e3 * p.cam_from_obj.translation.z(), 1)});
    }
    std::cout << FormatTable({"obj_id", "status", "score", "t (mm)"}, rows);
    for (const auto& [stage, ms] : result.value().timings.stages_ms) std::cout << stage << " " << Fixed(ms, 2) << " ms, ";
    std::cout << "total " << Fixed(total_ms, 2) << " ms\n";
  }
  return kExitOk;
}

// --- a dataset split: the same command as eval --config (RunSplitEval) ---------------------

int RunDataset(const RunArgs& args) {
  SplitEvalArgs split;
  split.dataset = args.dataset;
  split.split = args.split;
  split.split_given = args.split_given;
  split.preset = args.preset;
  split.config = args.config;
  split.overrides = args.overrides;
  if (!args.compare_voter.empty()) split.compare_voters = {args.compare_voter};
  split.fail_fast = args.fail_fast;
  split.max_frames = args.max_frames;
  split.keypoints = args.keypoints;
  split.no_vsd = !args.vsd;
  if (!args.out.empty()) {
    split.out = args.out;
    split.overlays = 5;
  } else {
    split.out = "posevote-run";
  }
  split.json = args.json_path;
  if (!ApplyDatasetPreset(split)) return kExitUsage;
  return RunSplitEval(split);
}

int RunCommand(const RunArgs& args) {
  const bool frame_mode = !args.rgb.empty() || !args.depth.empty() || !args.camera.empty();
  if (frame_mode == !args.dataset.empty()) {
    std::cerr << "error: run needs either --rgb, --depth and --camera (one frame) or --dataset (a BOP split)\n";
    return kExitUsage;
  }
  if (frame_mode && (args.rgb.empty() || args.depth.empty() || args.camera.empty())) {
    std::cerr << "error: one frame needs all of --rgb, --depth and --camera\n";
    return kExitUsage;
  }
  return frame_mode ? RunFrame(args) : RunDataset(args);
}

}  // namespace

void AddRunCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* cmd = app.add_subcommand("run", "run a pipeline config on one RGB-D frame, or score it over a BOP split");
  cmd->add_option("--config", args->config, "pipeline config")->required()->check(CLI::ExistingFile);
  cmd->add_option("--rgb", args->rgb, "colour image (PNG/JPEG)")->check(CLI::ExistingFile);
  cmd->add_option("--depth", args->depth, "16-bit depth image (BOP: value × depth_scale = mm)")->check(CLI::ExistingFile);
  cmd->add_option("--camera", args->camera, "BOP camera.json (fx, fy, cx, cy, width, height, depth_scale)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--objects", args->objects,
                  "BOP models folder: models_info.json, obj_NNNNNN.ply, obj_NNNNNN_keypoints.json (default: models/ "
                  "beside the camera file)")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--depth-scale", args->depth_scale, "mm per depth unit (default: the camera file's, else 1)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--dataset", args->dataset, "BOP dataset root: score every image of --split")->check(CLI::ExistingDirectory);
  cmd->add_option("--split", args->split, "split folder of --dataset")->capture_default_str();
  cmd->add_option("--max-frames", args->max_frames, "score at most N images of the split (0 = all)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--compare-voter", args->compare_voter, "with --dataset: also vote the same fields with this voter");
  cmd->add_flag("--fail-fast", args->fail_fast, "with --dataset: stop at the first frame the pipeline refuses");
  cmd->add_flag("--vsd", args->vsd, "with --dataset: also compute VSD (as eval does by default)");
  cmd->add_option("--keypoints", args->keypoints, "keypoints per object when a model has no keypoints file")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--out", args->out, "output folder: overlay PNGs (one frame: overlay.png; --dataset: the first 5 "
                                      "frames per voter), and with --dataset the CSVs, eval.json and the accuracy chart "
                                      "(default posevote-run)");
  cmd->add_option("--json", args->json_path, "write the result as JSON to this file (one frame: default stdout)");
  cmd->add_option("--set", args->overrides, "override a config value (repeatable)")->take_all();
  cmd->add_option("--preset", args->preset,
                  "with --dataset: dataset preset ycbv, lm, lmo, tless, mp6d or none (default: the folder's name; "
                  "docs/datasets.md); --split overrides its split");
  cmd->callback([args, cmd, exit_code] {
    args->split_given = cmd->count("--split") > 0;
    *exit_code = RunCommand(*args);
  });
}

}  // namespace posevote::apps
