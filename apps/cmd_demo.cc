// demo: the main job on an embedded default. A held-out synthetic scene goes through the
// pipeline with WVWV, then through the same pipeline with MeanShift (the voter swap, one config
// line apart); prints a per-object table and writes overlay PNGs.
//
// The fields come from the shipped DFTr-tiny model (predictor/learned, models/dftr-synth-tiny.pt,
// trained by `posevote train` on `posevote synth` data: docs/training.md); `--predictor oracle`
// swaps in ground-truth fields degraded by noise. The held-out scene is written by the same
// generator as the training data, with a seed the training never used.
#include <filesystem>
#include <algorithm>
#include <thread>
#include <tuple>
#include <iostream>

#include <opencv2/imgcodecs.hpp>

#include "cli_util.h"
#include "commands.h"
#include "experiment.h"
#include "posevote/config/node.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/nn/trainer.h"
#include "posevote/pipeline/synthetic_dataset.h"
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

struct VoterRun {
  std::string label;
  std::unique_ptr<pipeline::Pipeline> pipeline;
  std::vector<ObjectScore> scores;
};

int RunDemo(const DemoArgs& args) {
  const bool learned = args.predictor == "learned";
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
  PluginContext& ctx = Plugins();
  std::vector<VoterRun> runs;
  for (const auto& [label, swap] : std::vector<std::pair<std::string, std::string>>{
           {"wvwv", ""}, {"meanshift", "voter={type: voter/meanshift}"}}) {
    util::Diagnostics diagnostics;
    auto root = learned ? config::ParseYamlString(kDemoConfig, kDemoConfigName, diagnostics)
                        : config::ParseYamlString(kOracleConfig, kOracleConfigName, diagnostics);
    std::vector<std::string> run_overrides = overrides;
    if (!swap.empty()) run_overrides.push_back(swap);
    std::optional<pipeline::LoadedConfig> loaded;
    if (root) {
      loaded = pipeline::LoadPipelineConfigTree(std::move(*root), "", run_overrides, ctx.loader, ctx.registry, diagnostics);
    }
    std::unique_ptr<pipeline::Pipeline> composed;
    if (loaded) composed = pipeline::Pipeline::Compose(loaded->options, ctx.registry, diagnostics);
    PrintDiagnostics(diagnostics, std::cerr);
    if (composed == nullptr) return kExitUsage;
    runs.push_back({label, std::move(composed), {}});
  }

  // The held-out scene: `posevote synth`'s generator at the network's input size, seed >= 1e6.
  pipeline::SyntheticDatasetOptions synth;
  synth.num_scenes = 1;
  synth.frames_per_scene = args.frames;
  synth.seed = static_cast<std::uint64_t>(args.seed);
  std::tie(synth.width, synth.height) = DemoImageSize(runs[0].pipeline->options());
  synth.num_threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const fs::path data_root = fs::path(args.out) / "heldout";
  std::error_code ec;
  fs::remove_all(data_root, ec);
  auto generated = pipeline::GenerateSyntheticDataset(data_root, synth);
  if (!generated.ok()) {
    std::cerr << "error: demo: synthesising the held-out scene: " << generated.status().ToString() << "\n";
    return kExitFailure;
  }
  auto data = nn::TrainingSet::Open(data_root, "test", kDemoKeypoints);
  if (!data.ok()) {
    std::cerr << "error: demo: " << data.status().ToString() << "\n";
    return kExitFailure;
  }
  const pipeline::ObjectSet& objects = data.value().objects();

  std::cout << "posevote demo: " << data.value().size() << " held-out synthetic frame(s) " << synth.width << "x"
            << synth.height << " (seed " << args.seed << ", written to " << data_root.string() << "), "
            << objects.size() << " objects\n";
  if (learned) {
    std::cout << "fields: predictor/learned, DFTr-tiny (configs/dftr-tiny.yaml) with weights " << weights << "\n";
  } else {
    std::cout << "fields: predictor/oracle (ground truth + 8 deg angular noise, 20 % outliers), not a network\n";
  }
  std::cout << "voters: voter/wvwv, then voter/meanshift (one config line apart), solver/kabsch\n\n";

  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> images;
  for (std::size_t i = 0; i < data.value().size(); ++i) {
    auto frame = data.value().LoadFrame(i);
    if (!frame.ok()) {
      std::cerr << "error: demo: " << frame.status().ToString() << "\n";
      return kExitFailure;
    }
    const std::string frame_name = "frame" + std::to_string(i);
    for (VoterRun& run : runs) {
      auto result = run.pipeline->Run(frame.value(), objects);
      if (!result.ok()) {
        std::cerr << "error: frame " << frame.value().frame_id << " (" << run.label << "): " << result.status().ToString()
                  << "\n";
        return kExitFailure;
      }
      const std::vector<ObjectScore> scores =
          ScoreFrame(result.value().poses, frame.value(), objects, result.value().prediction.has_center);
      for (const ObjectScore& s : scores) {
        rows.push_back({frame.value().frame_id, s.name, run.label, s.ok ? Fixed(s.add_s_mm, 2) : s.status,
                        s.ok ? (s.correct ? "yes" : "no") : "-", s.ok ? Fixed(s.keypoint_error_mm, 2) : "-",
                        s.ok ? Fixed(s.vote_ms, 3) : "-"});
      }
      run.scores.insert(run.scores.end(), scores.begin(), scores.end());
      const std::string image = (fs::path(args.out) / (frame_name + "_" + run.label + ".png")).string();
      cv::imwrite(image, DrawOverlay(frame.value(), result.value().poses, scores, objects,
                                     "posevote demo: " + run.label + " (" + frame.value().frame_id + ")"));
      images.push_back(image);
    }
  }
  std::cout << FormatTable({"frame", "object", "voter", "ADD-S mm", "ADD(-S)<0.1d", "kp err mm", "vote ms"}, rows);

  std::vector<std::vector<std::string>> summary;
  for (const VoterRun& run : runs) {
    const ScoreSummary s = Summarise(run.scores);
    summary.push_back({run.label, std::to_string(s.trials), Fixed(s.add_s_auc, 2), Fixed(s.add_or_adds_auc, 2),
                       Fixed(100 * s.accuracy, 1), Fixed(s.keypoint_error_mean_mm, 2), Fixed(s.vote_ms_mean, 3)});
  }
  std::cout << "\n"
            << FormatTable({"voter", "objects", "ADD-S AUC", "ADD(-S) AUC", "ADD(-S)<0.1d %", "kp err mm", "vote ms"},
                           summary);
  const double wvwv_ms = Summarise(runs[0].scores).vote_ms_mean, ms_ms = Summarise(runs[1].scores).vote_ms_mean;
  std::cout << "\nMeanShift / WVWV voting time: "
            << (wvwv_ms > 0 ? Fixed(ms_ms / wvwv_ms, 1) + "x" : std::string("n/a (no object was detected)")) << "\n";
  std::cout << "\noverlays (green: correct pose, red: miss; yellow crosses: voted keypoints, blue circles: true):\n";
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
