// Experiments shared by `run --dataset`, `eval --config`, `train` (validation), `vote-bench` and
// `demo`: the frames of a split, one frame through a pipeline (and re-voted by others), per-stage
// timings, per-object errors against ground truth, aggregation, and the table/PNG outputs.
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "posevote/io/bop.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::apps {

// The images (scene_id, im_id) of `dataset`'s split, scene by scene in id order, at most
// `max_frames` of them (0: all). Errors: those of BopDataset::ImageIds; kNotFound (naming the
// split folder) when there is no image.
util::Result<std::vector<std::pair<int, int>>> SplitImages(const io::BopDataset& dataset, int max_frames);

// One frame of an experiment: `first` runs the whole frame (preprocess, predict, mask filter,
// vote, solve); each of `revoters` votes and solves the *same* mask-filtered fields of `first`
// (pipeline::SplitByObject → EstimatePose), so voters are compared on identical network output
// (the paper's voting ablation from one forward pass).
struct FrameRun {
  std::vector<std::vector<pipeline::PoseEstimate>> poses;  // [0] first's, [i] revoters[i − 1]'s
  bool has_center = false;                                 // the fields include the center
  std::vector<std::pair<std::string, double>> stages_ms;   // first's: "preprocess", then Run's stages
  double total_ms = 0;                                     // first's wall time, preprocessing included
};
// Errors: the frame's preprocessing or pipeline failure, prefixed with the frame id.
util::Result<FrameRun> RunExperimentFrame(const pipeline::Pipeline& first,
                                          const std::vector<const pipeline::Pipeline*>& revoters,
                                          const pipeline::Frame& frame, const pipeline::ObjectSet& objects);

// Per-stage times over many frames: mean and 95th percentile (nearest rank) of each stage, in
// the order the stages first appeared.
class StageTimes {
 public:
  void Add(const std::vector<std::pair<std::string, double>>& stages_ms);
  struct Stat {
    std::string stage;
    double mean_ms = 0, p95_ms = 0;
    int frames = 0;
  };
  std::vector<Stat> Stats() const;
  std::string Line() const;  // "preprocess 5.22 (p95 6.46)  predict 176.43 (p95 338.27)  …"

 private:
  std::vector<std::string> order_;
  std::map<std::string, std::vector<double>> ms_;
};

// The q-quantile (0–1) of `values` by nearest rank; 0 for none.
double Percentile(std::vector<double> values, double q);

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

// Scores `estimate` against the ground truth of its object in `frame`. A missing ground truth
// or a failed estimate gives ok = false (errors are then set to +inf so they count as misses).
ObjectScore ScoreEstimate(const pipeline::PoseEstimate& estimate, const pipeline::Frame& frame,
                          const pipeline::ObjectSet& objects, bool has_center);

// One score per ground-truth instance of `frame`: the estimate of its object among `poses` when
// there is one, else a miss (ok = false, errors +inf), so AUCs over these count missed objects.
std::vector<ObjectScore> ScoreFrame(const std::vector<pipeline::PoseEstimate>& poses, const pipeline::Frame& frame,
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

// A line chart (x → y per series) drawn with OpenCV, written as PNG. Series keep their order.
struct ChartSeries {
  std::string name;
  std::vector<double> x, y;
};
cv::Mat DrawLineChart(const std::vector<ChartSeries>& series, const std::string& title, const std::string& x_label,
                      const std::string& y_label);

// The frame's RGB with, per estimate, the posed model points (green when correct, red when
// not, cyan when `scores` has no entry for it: no ground truth), its axes, the voted keypoints
// (yellow) and the true keypoints (blue), as BGR for imwrite.
cv::Mat DrawOverlay(const pipeline::Frame& frame, const std::vector<pipeline::PoseEstimate>& estimates,
                    const std::vector<ObjectScore>& scores, const pipeline::ObjectSet& objects,
                    const std::string& caption);

}  // namespace posevote::apps
