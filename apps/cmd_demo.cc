// demo: the main job on an embedded default. A held-out synthetic scene goes through the
// pipeline with WVWV, and MeanShift re-votes the same fields of the same forward pass (the voter
// swap; pipeline/experiment.h); every figure comes from eval::EvaluateBopResults; prints a table
// per instance and per voter and writes overlay PNGs. `--predictor oracle` needs no LibTorch.
//
// The fields come from the shipped DFTr-tiny model (predictor/learned, models/dftr-synth-tiny.pt,
// trained by `posevote train` on `posevote synth` data: docs/training.md); `--predictor oracle`
// swaps in ground-truth fields degraded by noise. The held-out scene is written by the same
// generator as the training data, with a seed the training never used.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <thread>
#include <tuple>
#include <iostream>

#include <opencv2/imgcodecs.hpp>

#include "cli_util.h"
#include "commands.h"
#include "experiment.h"
#include "overlay.h"
#include "posevote/config/node.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/eval/evaluation.h"
#include "posevote/io/bop.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/pipeline/experiment.h"
#include "posevote/synth/dataset.h"
#include "demo_config.h"

namespace posevote::apps {

namespace {

namespace fs = std::filesystem;

// The demo's pipeline: configs/dftr-tiny.yaml, embedded at build time (demo_config.h), with the
// weights path and the voter set from the command line.
constexpr const char* kDemoConfigName = "<embedded configs/dftr-tiny.yaml>";
// The oracle stand-in (`--predictor oracle`): ground-truth fields degraded by noise.
constexpr const char* kOracleConfigName = "<embedded oracle demo config>";
constexpr const char* kOracleConfig = R"(posevote: 1
preprocess: {num_points: 2048, seed: 0, normals: none, pyramid: {levels: 0}}  # the oracle reads neither
predictor:
  type: predictor/oracle
  params: {angular_noise_deg: 8.0, magnitude_noise: 0.05, outlier_fraction: 0.2, seed: 0}
mask_filter: {enabled: false}
voter: {type: voter/wvwv, params: {top_k: 80}}
solver: {type: solver/kabsch}
)";
constexpr const char* kShippedWeights = "models/dftr-synth-tiny.pt";

// Held-out frames: seeds from here on are never used for training data (`posevote synth` and
// the training recipes use seeds below 1 000 000).
constexpr int kDemoFirstSeed = 1000000;

struct DemoArgs {
  std::string out = "posevote-demo";
  int frames = 4;
  int seed = kDemoFirstSeed;
  std::string predictor = "learned";
  std::string weights;  // empty: models/dftr-synth-tiny.pt in the working directory, then in the source tree
  std::vector<std::string> overrides;
};

// The shipped weights: relative to the working directory first, then the source tree.
std::string FindShippedWeights() {
  for (const fs::path& candidate : {fs::path(kShippedWeights), fs::path(POSEVOTE_SOURCE_DIR) / kShippedWeights}) {
    std::error_code ec;
    if (fs::is_regular_file(candidate, ec)) return candidate.string();
  }
  return {};
}

// The keypoint count of the held-out dataset's keypoint files (`posevote synth` writes FPS 8 +
// center, which is also what DFTr-tiny's head predicts).
constexpr int kDemoKeypoints = 8;

// The image size the scene is synthesised at: the learned predictor's input size, or, for the
// oracle (which takes any size), DFTr-tiny's 160×120 so that both modes see the same scene.
std::pair<int, int> DemoImageSize(const pipeline::PipelineOptions& options) {
  int width = 160, height = 120;
  if (const config::ConfigNode* w = options.predictor.params.is_map() ? options.predictor.params.Find("image_width") : nullptr) {
    if (w->is_scalar() && w->AsInt()) width = static_cast<int>(*w->AsInt());
  }
  if (const config::ConfigNode* h = options.predictor.params.is_map() ? options.predictor.params.Find("image_height") : nullptr) {
    if (h->is_scalar() && h->AsInt()) height = static_cast<int>(*h->AsInt());
  }
  return {width, height};
}

int RunDemo(const DemoArgs& args) {
  const bool learned = args.predictor == "learned";
#ifndef POSEVOTE_WITH_TORCH
  if (learned) {
    std::cerr << "error: demo: this posevote was built without LibTorch, so it cannot run the shipped network; "
                 "--predictor oracle runs the demo on ground-truth fields\n";
    return kExitUsage;
  }
#endif
  std::vector<std::string> overrides = args.overrides;
  std::string weights = args.weights;
  if (learned) {
    if (weights.empty()) weights = FindShippedWeights();
    if (weights.empty()) {
      std::cerr << "error: demo: the shipped weights " << kShippedWeights << " are not in the working directory nor in "
                << POSEVOTE_SOURCE_DIR << "; pass --weights FILE, or --predictor oracle for ground-truth fields\n";
      return kExitFailure;
    }
    overrides.insert(overrides.begin(), "predictor.params.weights=" + weights);
  }
  // One pipeline (one forward pass per frame); MeanShift re-votes its fields.
  PluginContext& ctx = Plugins();
  const ConfigLoader load = [&](const std::vector<std::string>& extra) -> std::optional<pipeline::LoadedConfig> {
    util::Diagnostics diagnostics;
    auto root = learned ? config::ParseYamlString(kDemoConfig, kDemoConfigName, diagnostics)
                        : config::ParseYamlString(kOracleConfig, kOracleConfigName, diagnostics);
    std::vector<std::string> all = overrides;
    all.insert(all.end(), extra.begin(), extra.end());
    std::optional<pipeline::LoadedConfig> loaded;
    if (root) loaded = pipeline::LoadPipelineConfigTree(std::move(*root), "", all, ctx.loader, ctx.registry, diagnostics);
    PrintDiagnostics(diagnostics, std::cerr);
    return loaded;
  };
  auto composed = ComposeExperiment(load, {"voter/meanshift"});
  if (!composed) return kExitUsage;

  // The held-out scene: `posevote synth`'s generator at the network's input size, seed >= 1e6.
  synth::SyntheticDatasetOptions synth;
  synth.num_scenes = 1;
  synth.frames_per_scene = args.frames;
  synth.seed = static_cast<std::uint64_t>(args.seed);
  std::tie(synth.width, synth.height) = DemoImageSize(composed->pipeline->options());
  synth.num_threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const fs::path data_root = fs::path(args.out) / "heldout";
  std::error_code ec;
  fs::remove_all(data_root, ec);
  auto generated = synth::GenerateSyntheticDataset(data_root, synth);
  if (!generated.ok()) {
    std::cerr << "error: demo: synthesising the held-out scene: " << generated.status().ToString() << "\n";
    return kExitFailure;
  }
  auto source = pipeline::SplitSource::Open(data_root, "test", kDemoKeypoints);
  if (!source.ok()) {
    std::cerr << "error: demo: " << source.status().ToString() << "\n";
    return kExitFailure;
  }
  io::BopDatasetOptions dataset_options;
  dataset_options.split = "test";
  auto dataset = io::BopDataset::Open(data_root, dataset_options);
  if (!dataset.ok()) {
    std::cerr << "error: demo: " << dataset.status().ToString() << "\n";
    return kExitFailure;
  }
  const pipeline::ObjectSet& objects = source.value().objects();

  std::cout << "posevote demo: " << source.value().size() << " held-out synthetic frame(s) " << synth.width << "x"
            << synth.height << " (seed " << args.seed << ", written to " << data_root.string() << "), "
            << objects.size() << " objects\n";
  if (learned) {
    std::cout << "fields: predictor/learned, DFTr-tiny (configs/dftr-tiny.yaml) with weights " << weights << "\n";
  } else {
    std::cout << "fields: predictor/oracle (ground truth + 8 deg angular noise, 20 % outliers), not a network\n";
  }
  std::cout << "voters: " << composed->pipeline->options().voter.type
            << ", then voter/meanshift re-voting the same fields of the same forward pass; solver/kabsch\n\n";

  KeptFrames kept(static_cast<int>(source.value().size()));
  std::vector<pipeline::ExperimentSink*> sinks = {&kept};
  auto run = pipeline::RunExperiment(*composed->pipeline, composed->compare, source.value(), {}, sinks);
  if (!run.ok()) {
    std::cerr << "error: demo: " << run.status().ToString() << "\n";
    return kExitFailure;
  }
  const pipeline::ExperimentReport& report = run.value();
  if (report.refused_frames > 0) std::cout << RefusalSummary(report) << "\n";
  const std::vector<std::string> labels = {"wvwv", "meanshift"};
  std::vector<eval::EvaluationReport> scores;
  eval::EvaluationOptions base;
  base.vsd = false;
  for (std::size_t v = 0; v < report.voters.size(); ++v) {
    auto evaluated = eval::EvaluateBopResults(dataset.value(), report.voters[v].results,
                                              ScoringOptions(report, v, objects, base));
    if (!evaluated.ok()) {
      std::cerr << "error: demo: " << evaluated.status().ToString() << "\n";
      return kExitFailure;
    }
    scores.push_back(std::move(evaluated).value());
  }
  // One row per ground-truth instance and voter; hits and misses marked in colour on a terminal.
  const auto verdict = [](bool found, bool hit) -> std::string { return hit ? "HIT" : found ? "MISS" : "MISS (no pose)"; };
  std::vector<std::vector<std::string>> rows;
  for (std::size_t v = 0; v < scores.size(); ++v) {
    for (const eval::InstanceScore& s : scores[v].instance_scores) {
      const auto model = objects.find(s.obj_id);
      const bool found = std::isfinite(s.add_s_m);
      rows.push_back({io::BopId(s.scene_id) + "/" + io::BopId(s.im_id), model != objects.end() ? model->second.name : "?",
                      labels[v], verdict(found, s.add_or_adds_correct),
                      found ? Fixed(1e3 * s.add_or_adds_m, 1) : "-", found ? Fixed(1e3 * s.add_s_m, 1) : "-",
                      std::isfinite(s.keypoint_error_m) ? Fixed(1e3 * s.keypoint_error_m, 1) : "-"});
    }
  }
  std::string table = FormatTable({"frame", "object", "voter", "ADD(-S) < 0.1 d", "ADD(-S) mm", "ADD-S mm", "kp err mm"}, rows);
  if (isatty(STDOUT_FILENO) == 1) {  // green HIT, red MISS (after the columns are aligned)
    const std::string reset = "\033[0m";
    for (const auto& [word, code] : {std::pair<std::string, std::string>{"HIT ", "\033[1;32m"}, {"MISS", "\033[1;31m"}}) {
      const std::string marked = code + word + reset;
      for (std::size_t at = table.find(" " + word); at != std::string::npos; at = table.find(" " + word, at + 1 + marked.size())) {
        table.replace(at + 1, word.size(), marked);
      }
    }
  }
  std::cout << table;
  std::vector<std::vector<std::string>> summary;
  for (std::size_t v = 0; v < scores.size(); ++v) {
    const eval::EvaluationReport& r = scores[v];
    int hits = 0;
    for (const eval::InstanceScore& s : r.instance_scores) hits += s.add_or_adds_correct ? 1 : 0;
    summary.push_back({labels[v], std::to_string(hits) + " / " + std::to_string(r.instances),
                       Fixed(100 * r.add_or_adds_accuracy, 1), Fixed(r.add_s_auc_all, 2), Fixed(r.add_or_adds_auc_all, 2),
                       r.keypoint_instances > 0 ? Fixed(1e3 * r.keypoint_error_mean_m, 1) : "-",
                       Fixed(MeanVoteMs(report.voters[v]), 3)});
  }
  const std::string summary_table = FormatTable(
      {"voter", "hits / objects", "ADD(-S)<0.1d %", "ADD-S AUC", "ADD(-S) AUC", "kp err mm", "vote ms"}, summary);
  std::cout << "\n" << summary_table;
  const double wvwv_ms = MeanVoteMs(report.voters[0]), ms_ms = MeanVoteMs(report.voters[1]);
  const std::string speed = "MeanShift / WVWV voting time: " +
                            (wvwv_ms > 0 ? Fixed(ms_ms / wvwv_ms, 1) + "x" : std::string("n/a (no object was detected)"));
  std::cout << "\n" << speed << "\n";

  // Overlays: each frame and voter (the scorer says which estimates are correct), and the summary
  // sheet: the frames side by side for both voters, with the table.
  std::vector<std::string> images;
  std::vector<std::vector<cv::Mat>> tiles;
  for (const KeptFrames::Kept& k : kept.kept()) {
    tiles.emplace_back();
    for (std::size_t v = 0; v < report.voters.size(); ++v) {
      const std::string image = (fs::path(args.out) / ("frame" + std::to_string(k.outcome.index) + "_" + labels[v] + ".png")).string();
      cv::Mat overlay = DrawOverlay(k.frame, k.outcome.poses[v], OverlayMarks(k, v, report.voters[v], scores[v]), objects,
                                    "posevote demo: " + labels[v] + " (frame " + k.outcome.frame_id + ")");
      if (util::Status s = WritePng(image, overlay); !s.ok()) {
        std::cerr << "error: demo: " << s.message() << "\n";
        return kExitFailure;
      }
      images.push_back(image);
      tiles.back().push_back(std::move(overlay));
    }
  }
  const std::string sheet_path = (fs::path(args.out) / "summary.png").string();
  const cv::Mat sheet = DrawSummarySheet(
      "posevote demo: " + std::string(learned ? "DFTr-tiny" : "oracle fields") + ", " +
          std::to_string(source.value().size()) + " held-out frames (seed " + std::to_string(args.seed) + ")",
      {"WVWV (" + composed->pipeline->options().voter.type + ")", "MeanShift (voter/meanshift), same fields"}, tiles,
      summary_table + "\n" + speed);
  if (util::Status s = WritePng(sheet_path, sheet); !s.ok()) {
    std::cerr << "error: demo: " << s.message() << "\n";
    return kExitFailure;
  }
  std::cout << "\nsummary sheet (every frame, both voters, the table): " << sheet_path << "\n";
  std::cout << "overlays (green: correct pose, red: miss; yellow crosses: voted keypoints, blue circles: true, "
               "white lines: the keypoint errors):\n";
  for (const auto& image : images) std::cout << "  " << image << "\n";
  return kExitOk;
}

}  // namespace

void AddDemoCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<DemoArgs>();
  CLI::App* cmd = app.add_subcommand("demo", "the main job: a held-out synthetic scene through WVWV, then MeanShift");
  cmd->add_option("--out", args->out, "folder for the overlay PNGs")->capture_default_str();
  cmd->add_option("--frames", args->frames, "number of held-out synthetic frames")->capture_default_str()->check(CLI::Range(1, 1000));
  cmd->add_option("--seed", args->seed, "seed of the first frame (held out from training)")->capture_default_str();
  cmd->add_option("--predictor", args->predictor, "learned (the shipped DFTr-tiny) or oracle (ground-truth fields)")
      ->capture_default_str()
      ->check(CLI::IsMember({"learned", "oracle"}));
  cmd->add_option("--weights", args->weights, "weights file (default: the shipped models/dftr-synth-tiny.pt)");
  cmd->add_option("--set", args->overrides, "override a value of the embedded config (repeatable)")->take_all();
  cmd->callback([args, exit_code] { *exit_code = RunDemo(*args); });
}

}  // namespace posevote::apps
