// One way through a split: the frames of a SplitSource → a composed Pipeline → per-object
// estimates, with the vote inputs of each object re-voted by compared voters (the paper's voting
// ablation from one forward pass: every voter sees the same fields, never a second network).
// `posevote eval --config`, `run --dataset`, `demo` and `train`'s validation are thin commands
// over RunExperiment; every figure they print is computed from its results by one scorer,
// eval::EvaluateBopResults (docs/metrics.md).
//
// Failure policy (one for every command): a frame the pipeline refuses (no points, no object
// found, …) is counted and reported, grouped by reason, and has no estimates, so its instances
// count as misses (as bop_toolkit counts a missing estimate); an object whose voting or solving
// fails is likewise counted and has no estimate. With ExperimentOptions::fail_fast the first
// refused frame ends the run with that error instead. A frame that cannot be read (a damaged
// file) is always an error.
//
// Thread-safety: RunExperiment runs frames one after another on the calling thread (the
// pipeline's stages use their own threads); sinks are called on that thread, in frame order.
#pragma once

#include <map>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "posevote/io/results.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/util/progress.h"
#include "posevote/util/status.h"

namespace posevote::pipeline {

// Per-stage wall times over many frames: mean and 95th percentile (nearest rank) of each stage,
// in the order the stages first appeared.
class StageTimes {
 public:
  void Add(const std::vector<std::pair<std::string, double>>& stages_ms);
  struct Stat {
    std::string stage;
    double mean_ms = 0, p95_ms = 0;
    int frames = 0;
  };
  std::vector<Stat> Stats() const;
  // Every time recorded per stage (ms, in Add order), the stages in order: Add({{stage, ms}}) of
  // each in turn rebuilds the same StageTimes (runs joined from shards, apps/experiment.h).
  std::vector<std::pair<std::string, std::vector<double>>> Samples() const;

 private:
  std::vector<std::string> order_;
  std::map<std::string, std::vector<double>> ms_;
};

// The q-quantile (0–1) of `values` by nearest rank; 0 for none.
double Percentile(std::vector<double> values, double q);

// A voter that re-votes the pipeline's fields (Pipeline::CreateVoter made it).
struct ComparedVoter {
  std::string key;  // "voter/meanshift"
  std::unique_ptr<Voter> voter;
};

struct ExperimentOptions {
  bool fail_fast = false;  // the first refused frame ends the run with its error
};

// What one frame gave.
struct ExperimentFrame {
  std::size_t index = 0;  // in the source
  int scene_id = 0, im_id = 0;
  std::string frame_id;
  util::Status status;     // not OK: the pipeline refused the frame (no poses)
  bool has_center = false; // the fields include the center
  // [0] the pipeline's voter, [1 + i] compare[i]: one estimate per object found (failed ones
  // carry their status; one per instance with instances.max > 1), sorted by obj_id.
  std::vector<std::vector<PoseEstimate>> poses;
  std::vector<std::pair<std::string, double>> stages_ms;  // "preprocess", then the pipeline's stages
  double total_ms = 0;                                    // the pipeline's wall time for the frame
};

// Receives every frame's outcome (overlays, live logs, …). A non-OK status ends the run with it.
class ExperimentSink {
 public:
  virtual ~ExperimentSink() = default;
  virtual util::Status OnFrame(const Frame& frame, const ExperimentFrame& outcome) = 0;
};

// One voter's estimates over the run.
struct VoterResults {
  std::string voter;                     // its key
  std::vector<io::BopResult> results;    // one per estimate with an OK status
  std::vector<Points3d> keypoints;       // aligned with results: the voted fields (camera frame, m)
  std::vector<double> vote_ms;           // aligned with results: the voter's wall time
  int failed_objects = 0;                // estimates that failed (voting or solving)
  std::vector<std::pair<std::string, int>> failures;  // reason → count, most common first
};

struct ExperimentReport {
  std::size_t frames = 0;          // frames run
  std::size_t refused_frames = 0;  // frames the pipeline refused
  std::vector<std::pair<std::string, int>> refusals;  // reason → count, most common first
  std::vector<std::pair<int, int>> images;            // (scene_id, im_id) of the frames run
  std::vector<VoterResults> voters;                   // [0] the pipeline's, then the compared ones
  StageTimes stage_times;                             // of the frames that ran
  bool has_center = false;
};

// Runs `pipeline` over every frame of `source` (see the file comment). `progress`, when given,
// is advanced once per frame. Errors: a frame that cannot be read; a sink's error; with
// fail_fast, the first refusal (prefixed with the frame id).
util::Result<ExperimentReport> RunExperiment(const Pipeline& pipeline, std::span<const ComparedVoter> compare,
                                             const SplitSource& source, const ExperimentOptions& options,
                                             std::span<ExperimentSink* const> sinks, util::ProgressBar* progress = nullptr);

}  // namespace posevote::pipeline
