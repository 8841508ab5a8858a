// What the commands share around the experiment runner (pipeline/experiment.h) and the scorer
// (eval/evaluation.h): composing a pipeline with compared voters, the scorer's options for a run,
// the split command itself (eval --config = run --dataset), vote-bench's per-trial statistics,
// and the table / PNG outputs.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json_fwd.hpp>
#include <opencv2/core/mat.hpp>

#include "posevote/eval/evaluation.h"
#include "posevote/io/bop.h"
#include "posevote/nn/distributed.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/experiment.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::apps {

// ---- one path through a split (eval --config, run --dataset, demo, train's validation) --------

// Loads the command's config with extra --set overrides appended (diagnostics printed); nullopt
// when it does not load.
using ConfigLoader = std::function<std::optional<pipeline::LoadedConfig>(const std::vector<std::string>& extra)>;
// The loader of a config file with the command's --set overrides.
ConfigLoader FileConfigLoader(const std::string& path, const std::vector<std::string>& overrides);

// A composed pipeline and the voters compared with it: each compare key is resolved as the config
// with `voter={type: KEY}` (so its params get their schema defaults), created and checked by
// Pipeline::CreateVoter. No second pipeline and no second network is made.
struct ComposedExperiment {
  pipeline::LoadedConfig config;
  std::unique_ptr<pipeline::Pipeline> pipeline;
  std::vector<pipeline::ComparedVoter> compare;
};
std::optional<ComposedExperiment> ComposeExperiment(const ConfigLoader& load, const std::vector<std::string>& compare_keys);

// The scorer's options for voter `voter` of `run`: only the images that ran are scored, with the
// voted fields and the objects' field points (keypoints, then the center when the fields have it).
eval::EvaluationOptions ScoringOptions(const pipeline::ExperimentReport& run, std::size_t voter,
                                       const pipeline::ObjectSet& objects, eval::EvaluationOptions base);
// Mean voting time per estimate (ms; 0 for none).
double MeanVoteMs(const pipeline::VoterResults& voter);
// "12 of 200 frames refused by the pipeline: 10 × kDegenerate: no points; 2 × …" ("" when none).
std::string RefusalSummary(const pipeline::ExperimentReport& run, std::size_t most = 3);
// "preprocess 5.22 (p95 6.46)  predict 176.43 (p95 338.27)  …"
std::string StageLine(const pipeline::StageTimes& times);

// Keeps the first `count` frames and their outcomes, for overlays drawn once the poses are scored.
class KeptFrames : public pipeline::ExperimentSink {
 public:
  explicit KeptFrames(int count) : count_(count) {}
  util::Status OnFrame(const pipeline::Frame& frame, const pipeline::ExperimentFrame& outcome) override;
  struct Kept {
    pipeline::Frame frame;
    pipeline::ExperimentFrame outcome;
  };
  const std::vector<Kept>& kept() const { return kept_; }

 private:
  int count_;
  std::vector<Kept> kept_;
};

// eval --config and run --dataset (the same command): the pipeline over a split, the voters
// compared on its fields, the BOP'19 CSVs, every figure from eval::EvaluateBopResults, the JSON
// report, overlays of the first frames. Exit code 0, 1 (bad data, or every frame refused), 2.
struct SplitEvalArgs {
  std::string dataset;
  std::string split = "test";
  std::string config;
  std::vector<std::string> overrides;
  std::vector<std::string> compare_voters;  // re-vote the same fields with these voters
  bool fail_fast = false;                   // stop at the first refused frame
  std::string csv;                          // the first voter's CSV (default under out)
  int max_frames = 0;
  int keypoints = 8;
  std::string json;                         // default OUT/eval.json
  std::string out = "posevote-eval";
  int overlays = 0;                         // overlay PNGs of the first N frames per voter
  std::string models_dir;                   // scoring models: empty = models_eval when present, else models
  std::string targets = "test_targets_bop19.json";
  std::vector<int> symmetric;
  // Dataset presets (io/bop_presets.h, `--preset`): "" = the preset named like the dataset
  // folder (none when no preset has that name), "none" = no preset. ApplyDatasetPreset fills
  // split, camera_file, targets, symmetric, models_dir and run_models_dir with the preset's values
  // where the command line gave none (the *_given flags), and the expected test image size and
  // depth scale, which are checked against the split's first image.
  std::string preset;
  bool split_given = false, targets_given = false, symmetric_given = false, models_dir_given = false;
  std::string camera_file;                  // under the root; "" = the reader's choice
  std::string run_models_dir = "models";    // the meshes and keypoints the pipeline reads
  int expected_width = 0, expected_height = 0;  // from a preset (0: not checked)
  double expected_depth_scale_mm = 0;           // likewise
  bool no_vsd = false;
  int threads = 0;
  // Sharding (docs/scale-out.md): "I/N" runs shard I of N (SceneShard) and writes its CSVs plus
  // the run beside the first (CSV.shard.json); `merge` lists such first CSVs of every shard, to
  // join and score as one run; `dist` (torch builds) joins a process group whose ranks run the
  // shards, rank 0 gathering the runs and writing the one CSV and report.
  std::string shard;
  std::vector<std::string> merge;
  nn::DistributedFlags dist;
};
int RunSplitEval(const SplitEvalArgs& args);
// Applies args.preset (see SplitEvalArgs) and prints what it set; false (after printing the
// error: an unknown name, with the known ones) when the preset does not exist.
bool ApplyDatasetPreset(SplitEvalArgs& args);

// ---- sharded runs -----------------------------------------------------------------------------

// The frames [begin, end) of shard `shard` (0-based) of `num_shards`: consecutive whole scenes
// (the frames are in scene order), cut at the scene boundary nearest to k/num_shards of the
// frame count (at least one scene per shard), so the shards are balanced by frames and, joined in
// shard order, are the one process's order. A shard is empty only with fewer scenes than shards.
std::pair<std::size_t, std::size_t> SceneShard(const pipeline::SplitSource& source, int shard, int num_shards);
// "I/N" → (I, N); kInvalidArgument naming --shard otherwise.
util::Result<std::pair<int, int>> ParseShard(const std::string& text);
// A run as JSON (every estimate, voted keypoints, failures, refusals, per-stage times; numbers
// round-trip exactly) and back (kParseError naming the field).
nlohmann::json RunToJson(const pipeline::ExperimentReport& run);
util::Result<pipeline::ExperimentReport> RunFromJson(const nlohmann::json& json);
// The runs of consecutive shards, in shard order, as one run: what one process would report
// (failure and refusal counts added up, most common first).
pipeline::ExperimentReport MergeRuns(const std::vector<pipeline::ExperimentReport>& runs);

// ---- vote-bench's per-trial statistics (in-memory synthetic frames, no BOP split) ----------

// One object's result in one trial.
struct ObjectScore {
  int obj_id = 0;
  std::string name;
  bool ok = false;            // the pipeline returned a pose
  std::string status;         // "ok" or the failure
  double keypoint_error_mm = 0;  // mean over fields of ‖voted − true‖
  double add_s_mm = 0;        // ADD-S (closest-point) error
  double add_or_adds_mm = 0;  // ADD for asymmetric, ADD-S for symmetric objects
  bool correct = false;       // ADD(-S) < 0.1 · diameter
  double vote_ms = 0;         // voter wall time for this object
};

// Scores `estimate` against the ground truth of its object in `frame` (with several instances of
// it, the one with the smallest ADD(-S) error to the estimate). A missing ground truth
// or a failed estimate gives ok = false (errors are then set to +inf so they count as misses).
ObjectScore ScoreEstimate(const pipeline::PoseEstimate& estimate, const pipeline::Frame& frame,
                          const pipeline::ObjectSet& objects, bool has_center);

// Summary of many scores.
struct ScoreSummary {
  int trials = 0, failures = 0;
  double keypoint_error_mean_mm = 0, keypoint_error_median_mm = 0;
  double add_s_mean_mm = 0;
  double accuracy = 0;         // fraction with ADD(-S) < 0.1 d
  double add_s_auc = 0;        // YCB-Video AUC of ADD-S (0–100)
  double add_or_adds_auc = 0;  // YCB-Video AUC of ADD(-S) (0–100)
  double vote_ms_mean = 0;
};
ScoreSummary Summarise(const std::vector<ObjectScore>& scores);

// A plain-text table with aligned columns.
std::string FormatTable(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows);
std::string Fixed(double value, int decimals);

// `image` (BGR) as a PNG at `path`, written atomically (util::WriteFileAtomically). Errors:
// kIoError naming the file.
util::Status WritePng(const std::string& path, const cv::Mat& image);

// A line chart (x → y per series) drawn with OpenCV, written as PNG. Series keep their order.
struct ChartSeries {
  std::string name;
  std::vector<double> x, y;
};
cv::Mat DrawLineChart(const std::vector<ChartSeries>& series, const std::string& title, const std::string& x_label,
                      const std::string& y_label);


}  // namespace posevote::apps
