// RunExperiment (experiment.h): frames → pipeline → per-object estimates, re-voted by the compared
// voters on the same fields.
#include "posevote/pipeline/experiment.h"

#include <algorithm>
#include <numeric>

#include "posevote/util/timer.h"

namespace posevote::pipeline {

namespace {

// reason → count, most common first (ties by first appearance).
class ReasonCounts {
 public:
  void Add(const std::string& reason) {
    for (auto& [r, n] : counts_) {
      if (r == reason) {
        ++n;
        return;
      }
    }
    counts_.emplace_back(reason, 1);
  }
  std::vector<std::pair<std::string, int>> Sorted() const {
    std::vector<std::pair<std::string, int>> out = counts_;
    std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
    return out;
  }

 private:
  std::vector<std::pair<std::string, int>> counts_;
};

void Record(const std::vector<PoseEstimate>& poses, int scene_id, int im_id, double total_ms, VoterResults& out,
            ReasonCounts& failures) {
  for (const PoseEstimate& p : poses) {
    if (!p.status.ok()) {
      ++out.failed_objects;
      failures.Add(p.status.ToString());
      continue;
    }
    io::BopResult r;
    r.scene_id = scene_id;
    r.im_id = im_id;
    r.obj_id = p.obj_id;
    r.score = p.score;
    r.cam_from_obj = p.cam_from_obj;
    r.time_s = total_ms / 1000.0;
    out.results.push_back(r);
    out.keypoints.push_back(p.keypoints.positions);
    double vote_ms = 0;
    for (const auto& [stage, ms] : p.timings.stages_ms) {
      if (stage == "vote") vote_ms += ms;
    }
    out.vote_ms.push_back(vote_ms);
  }
}

}  // namespace

void StageTimes::Add(const std::vector<std::pair<std::string, double>>& stages_ms) {
  for (const auto& [stage, ms] : stages_ms) {
    if (ms_.count(stage) == 0) order_.push_back(stage);
    ms_[stage].push_back(ms);
  }
}

std::vector<std::pair<std::string, std::vector<double>>> StageTimes::Samples() const {
  std::vector<std::pair<std::string, std::vector<double>>> samples;
  for (const std::string& stage : order_) samples.emplace_back(stage, ms_.at(stage));
  return samples;
}

std::vector<StageTimes::Stat> StageTimes::Stats() const {
  std::vector<Stat> stats;
  for (const std::string& stage : order_) {
    const std::vector<double>& v = ms_.at(stage);
    Stat s;
    s.stage = stage;
    s.frames = static_cast<int>(v.size());
    s.mean_ms = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
    s.p95_ms = Percentile(v, 0.95);
    stats.push_back(s);
  }
  return stats;
}

double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  return values[static_cast<std::size_t>(q * static_cast<double>(values.size() - 1) + 0.5)];
}

util::Result<ExperimentReport> RunExperiment(const Pipeline& pipeline, std::span<const ComparedVoter> compare,
                                             const SplitSource& source, const ExperimentOptions& options,
                                             std::span<ExperimentSink* const> sinks, util::ProgressBar* progress) {
  ExperimentReport report;
  report.voters.resize(1 + compare.size());
  report.voters[0].voter = pipeline.options().voter.type;
  for (std::size_t v = 0; v < compare.size(); ++v) report.voters[1 + v].voter = compare[v].key;
  ReasonCounts refusals;
  std::vector<ReasonCounts> failures(report.voters.size());
  bool center_known = false;
  const ObjectSet& objects = source.objects();
  for (std::size_t i = 0; i < source.size(); ++i) {
    auto frame = source.LoadFrame(i);
    if (!frame.ok()) return frame.status();
    ExperimentFrame outcome;
    outcome.index = i;
    std::tie(outcome.scene_id, outcome.im_id) = source.image(i);
    outcome.frame_id = frame.value().frame_id;
    outcome.poses.resize(report.voters.size());
    report.images.emplace_back(outcome.scene_id, outcome.im_id);
    ++report.frames;

    util::Stopwatch watch;
    auto observation = pipeline.Preprocess(frame.value());
    const double preprocess_ms = watch.ElapsedMs();
    util::Result<FrameResult> result =
        observation.ok() ? pipeline.RunObservation(frame.value(), observation.value(), objects)
                         : util::Result<FrameResult>(observation.status());
    outcome.total_ms = watch.ElapsedMs();
    if (!result.ok()) {
      outcome.status = result.status();
      if (options.fail_fast) {
        return util::Status(result.status().code(), "frame " + outcome.frame_id + ": " + result.status().message());
      }
      ++report.refused_frames;
      refusals.Add(result.status().ToString());
    } else {
      outcome.has_center = result.value().prediction.has_center;
      if (!center_known) {
        report.has_center = outcome.has_center;
        center_known = true;
      }
      outcome.stages_ms.emplace_back("preprocess", preprocess_ms);
      outcome.stages_ms.insert(outcome.stages_ms.end(), result.value().timings.stages_ms.begin(),
                               result.value().timings.stages_ms.end());
      report.stage_times.Add(outcome.stages_ms);
      outcome.poses[0] = result.value().poses;
      if (!compare.empty()) {
        // The same mask-filtered fields and instances, voted again: one forward pass for every voter.
        for (std::size_t v = 0; v < compare.size(); ++v) {
          outcome.poses[1 + v] =
              pipeline.EstimatePoses(result.value().votes, objects, outcome.has_center, *compare[v].voter);
        }
      }
      for (std::size_t v = 0; v < report.voters.size(); ++v) {
        Record(outcome.poses[v], outcome.scene_id, outcome.im_id, outcome.total_ms, report.voters[v], failures[v]);
      }
    }
    for (ExperimentSink* sink : sinks) PV_RETURN_IF_ERROR(sink->OnFrame(frame.value(), outcome));
    if (progress != nullptr) progress->Update(static_cast<std::int64_t>(i + 1));
  }
  report.refusals = refusals.Sorted();
  for (std::size_t v = 0; v < report.voters.size(); ++v) report.voters[v].failures = failures[v].Sorted();
  return report;
}

}  // namespace posevote::pipeline
