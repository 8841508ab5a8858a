#include "experiment.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <iostream>
#include <set>
#include <tuple>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "posevote/eval/metrics.h"
#include "posevote/util/files.h"
#include "posevote/util/timer.h"

namespace posevote::apps {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

const pipeline::ObjectGroundTruth* FindTruth(const pipeline::Frame& frame, int obj_id) {
  for (const auto& gt : frame.ground_truth) {
    if (gt.obj_id == obj_id) return &gt;
  }
  return nullptr;
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0;
  const std::size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  double m = values[mid];
  if (values.size() % 2 == 0) m = 0.5 * (m + *std::max_element(values.begin(), values.begin() + mid));
  return m;
}

}  // namespace

ConfigLoader FileConfigLoader(const std::string& path, const std::vector<std::string>& overrides) {
  return [path, overrides](const std::vector<std::string>& extra) {
    std::vector<std::string> all = overrides;
    all.insert(all.end(), extra.begin(), extra.end());
    return LoadConfigOrReport(path, all);
  };
}

std::optional<ComposedExperiment> ComposeExperiment(const ConfigLoader& load, const std::vector<std::string>& compare_keys) {
  auto loaded = load({});
  if (!loaded) return std::nullopt;
  PluginContext& ctx = Plugins();
  util::Diagnostics diagnostics;
  ComposedExperiment out;
  out.pipeline = ComposePipeline(loaded->options, diagnostics);
  PrintDiagnostics(diagnostics, std::cerr);
  if (out.pipeline == nullptr) return std::nullopt;
  for (const std::string& key : compare_keys) {
    // The config with only the voter replaced resolves the voter's params (schema defaults).
    auto swapped = load({"voter={type: " + key + "}"});
    if (!swapped) return std::nullopt;
    util::Diagnostics voter_diagnostics;
    auto voter = out.pipeline->CreateVoter(swapped->options.voter, "voter", ctx.registry, voter_diagnostics);
    PrintDiagnostics(voter_diagnostics, std::cerr);
    if (voter == nullptr) return std::nullopt;
    out.compare.push_back({key, std::move(voter)});
  }
  out.config = std::move(*loaded);
  return out;
}

eval::EvaluationOptions ScoringOptions(const pipeline::ExperimentReport& run, std::size_t voter,
                                       const pipeline::ObjectSet& objects, eval::EvaluationOptions base) {
  base.images = run.images;
  base.result_keypoints = run.voters[voter].keypoints;
  for (const auto& [obj_id, model] : objects) base.model_fields[obj_id] = model.FieldPoints(run.has_center);
  return base;
}

double MeanVoteMs(const pipeline::VoterResults& voter) {
  if (voter.vote_ms.empty()) return 0;
  return std::accumulate(voter.vote_ms.begin(), voter.vote_ms.end(), 0.0) / static_cast<double>(voter.vote_ms.size());
}

std::string RefusalSummary(const pipeline::ExperimentReport& run, std::size_t most) {
  if (run.refused_frames == 0) return "";
  std::string s = std::to_string(run.refused_frames) + " of " + std::to_string(run.frames) +
                  " frames refused by the pipeline (their objects count as misses): ";
  for (std::size_t i = 0; i < run.refusals.size() && i < most; ++i) {
    s += (i ? "; " : "") + std::to_string(run.refusals[i].second) + " x " + run.refusals[i].first;
  }
  if (run.refusals.size() > most) s += "; … (" + std::to_string(run.refusals.size() - most) + " more reasons)";
  return s;
}

std::string StageLine(const pipeline::StageTimes& times) {
  std::string line;
  for (const pipeline::StageTimes::Stat& s : times.Stats()) {
    line += s.stage + " " + Fixed(s.mean_ms, 2) + " (p95 " + Fixed(s.p95_ms, 2) + ")  ";
  }
  return line;
}

util::Status KeptFrames::OnFrame(const pipeline::Frame& frame, const pipeline::ExperimentFrame& outcome) {
  if (static_cast<int>(kept_.size()) < count_) kept_.push_back({frame, outcome});
  return util::Status();
}

util::Status WritePng(const std::string& path, const cv::Mat& image) {
  std::vector<unsigned char> png;
  if (!cv::imencode(".png", image, png)) return util::IoError(path + ": cannot encode the image as PNG");
  return util::WriteFileAtomically(path, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

std::string Fixed(double value, int decimals) {
  if (!std::isfinite(value)) return "-";
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  return buffer;
}

ObjectScore ScoreEstimate(const pipeline::PoseEstimate& estimate, const pipeline::Frame& frame,
                          const pipeline::ObjectSet& objects, bool has_center) {
  ObjectScore s;
  s.obj_id = estimate.obj_id;
  for (const auto& [stage, ms] : estimate.timings.stages_ms) {
    if (stage == "vote") s.vote_ms += ms;
  }
  auto model = objects.find(estimate.obj_id);
  const pipeline::ObjectGroundTruth* truth = FindTruth(frame, estimate.obj_id);
  s.keypoint_error_mm = s.add_s_mm = s.add_or_adds_mm = kInf;
  if (model != objects.end()) s.name = model->second.name;
  if (model == objects.end() || truth == nullptr) {
    s.status = "no ground truth for this object";
    return s;
  }
  if (!estimate.status.ok()) {
    s.status = estimate.status.ToString();
    return s;
  }
  const pipeline::ObjectModel& m = model->second;
  // Several instances of the object in the frame: the one the estimate is nearest to (by ADD(-S)).
  double add_or_adds = eval::AddOrAddSError(m.vertices, estimate.cam_from_obj, truth->cam_from_obj, m.symmetric);
  for (const pipeline::ObjectGroundTruth& other : frame.ground_truth) {
    if (other.obj_id != estimate.obj_id || &other == truth) continue;
    const double error = eval::AddOrAddSError(m.vertices, estimate.cam_from_obj, other.cam_from_obj, m.symmetric);
    if (error < add_or_adds) {
      add_or_adds = error;
      truth = &other;
    }
  }
  const Points3d true_fields = truth->cam_from_obj.Apply(m.FieldPoints(has_center));
  if (true_fields.rows() == estimate.keypoints.positions.rows()) {
    s.keypoint_error_mm = 1e3 * (estimate.keypoints.positions - true_fields).rowwise().norm().mean();
  }
  s.add_s_mm = 1e3 * eval::AddSError(m.vertices, estimate.cam_from_obj, truth->cam_from_obj);
  s.add_or_adds_mm = 1e3 * add_or_adds;
  s.correct = eval::IsCorrectByDiameter(add_or_adds, m.diameter);
  s.ok = true;
  s.status = "ok";
  return s;
}

ScoreSummary Summarise(const std::vector<ObjectScore>& scores) {
  ScoreSummary out;
  out.trials = static_cast<int>(scores.size());
  std::vector<double> kp, add_s_m, add_m;
  double add_s_sum = 0, vote_sum = 0;
  int correct = 0, finite_add_s = 0;
  for (const ObjectScore& s : scores) {
    vote_sum += s.vote_ms;
    add_s_m.push_back(s.add_s_mm / 1e3);
    add_m.push_back(s.add_or_adds_mm / 1e3);
    if (!s.ok) {
      ++out.failures;
      continue;
    }
    kp.push_back(s.keypoint_error_mm);
    add_s_sum += s.add_s_mm;
    ++finite_add_s;
    correct += s.correct ? 1 : 0;
  }
  if (!kp.empty()) {
    out.keypoint_error_mean_mm = std::accumulate(kp.begin(), kp.end(), 0.0) / static_cast<double>(kp.size());
    out.keypoint_error_median_mm = Median(kp);
  }
  out.add_s_mean_mm = finite_add_s > 0 ? add_s_sum / finite_add_s : kInf;
  if (out.trials > 0) {
    out.accuracy = static_cast<double>(correct) / out.trials;
    out.vote_ms_mean = vote_sum / out.trials;
    out.add_s_auc = eval::YcbVideoAuc(add_s_m);
    out.add_or_adds_auc = eval::YcbVideoAuc(add_m);
  }
  return out;
}

std::string FormatTable(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows) {
  std::vector<std::size_t> width(header.size());
  for (std::size_t c = 0; c < header.size(); ++c) width[c] = header[c].size();
  for (const auto& row : rows) {
    for (std::size_t c = 0; c < row.size() && c < width.size(); ++c) width[c] = std::max(width[c], row[c].size());
  }
  auto line = [&](const std::vector<std::string>& cells) {
    std::string s;
    for (std::size_t c = 0; c < width.size(); ++c) {
      const std::string cell = c < cells.size() ? cells[c] : "";
      // First column left-aligned (names), the rest right-aligned (numbers).
      const std::string pad(width[c] - cell.size(), ' ');
      s += (c == 0 ? cell + pad : pad + cell) + (c + 1 < width.size() ? "  " : "");
    }
    return s + "\n";
  };
  std::string out = line(header);
  std::size_t total = 0;
  for (std::size_t w : width) total += w + 2;
  out += std::string(total - 2, '-') + "\n";
  for (const auto& row : rows) out += line(row);
  return out;
}

cv::Mat DrawLineChart(const std::vector<ChartSeries>& series, const std::string& title, const std::string& x_label,
                      const std::string& y_label) {
  const int width = 800, height = 500, left = 80, right = 190, top = 50, bottom = 60;
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  double x_min = kInf, x_max = -kInf, y_max = 0;
  for (const auto& s : series) {
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.y[i])) continue;
      x_min = std::min(x_min, s.x[i]);
      x_max = std::max(x_max, s.x[i]);
      y_max = std::max(y_max, s.y[i]);
    }
  }
  if (!std::isfinite(x_min)) x_min = 0, x_max = 1;
  if (x_max <= x_min) x_max = x_min + 1;
  if (y_max <= 0) y_max = 1;
  y_max *= 1.1;
  const int plot_w = width - left - right, plot_h = height - top - bottom;
  auto to_px = [&](double x, double y) {
    return cv::Point(left + static_cast<int>((x - x_min) / (x_max - x_min) * plot_w),
                     top + plot_h - static_cast<int>(y / y_max * plot_h));
  };
  const cv::Scalar black(0, 0, 0), grey(200, 200, 200);
  for (int t = 0; t <= 5; ++t) {
    const double y = y_max * t / 5.0;
    cv::line(img, to_px(x_min, y), to_px(x_max, y), grey, 1);
    cv::putText(img, Fixed(y, y_max < 10 ? 2 : 1), {5, to_px(x_min, y).y + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, black);
    const double x = x_min + (x_max - x_min) * t / 5.0;
    cv::putText(img, Fixed(x, 2), {to_px(x, 0).x - 12, top + plot_h + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.4, black);
  }
  cv::rectangle(img, {left, top}, {left + plot_w, top + plot_h}, black, 1);
  cv::putText(img, title, {left, 30}, cv::FONT_HERSHEY_SIMPLEX, 0.6, black, 1, cv::LINE_AA);
  cv::putText(img, x_label, {left + plot_w / 2 - 60, height - 15}, cv::FONT_HERSHEY_SIMPLEX, 0.5, black, 1,
              cv::LINE_AA);
  cv::putText(img, y_label, {5, top - 10}, cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1, cv::LINE_AA);
  const std::vector<cv::Scalar> palette = {{0, 114, 178}, {213, 94, 0}, {0, 158, 115},
                                           {204, 121, 167}, {230, 159, 0}, {86, 180, 233}};
  for (std::size_t k = 0; k < series.size(); ++k) {
    const cv::Scalar colour = palette[k % palette.size()];
    const auto& s = series[k];
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.y[i])) continue;
      cv::circle(img, to_px(s.x[i], s.y[i]), 4, colour, cv::FILLED, cv::LINE_AA);
      if (i > 0 && std::isfinite(s.y[i - 1])) {
        cv::line(img, to_px(s.x[i - 1], s.y[i - 1]), to_px(s.x[i], s.y[i]), colour, 2, cv::LINE_AA);
      }
    }
    const int ly = top + 20 + 22 * static_cast<int>(k);
    cv::line(img, {left + plot_w + 15, ly}, {left + plot_w + 40, ly}, colour, 2, cv::LINE_AA);
    cv::putText(img, s.name, {left + plot_w + 46, ly + 5}, cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1, cv::LINE_AA);
  }
  return img;
}

// ---- sharded runs ------------------------------------------------------------------------------

std::pair<std::size_t, std::size_t> SceneShard(const pipeline::SplitSource& source, int shard, int num_shards) {
  const std::size_t n = source.size();
  // Scene boundaries: 0, the first frame of each later scene, n (m scenes: m + 1 boundaries).
  std::vector<std::size_t> bounds = {0};
  for (std::size_t i = 1; i < n; ++i) {
    if (source.image(i).first != source.image(i - 1).first) bounds.push_back(i);
  }
  if (n > 0) bounds.push_back(n);
  const std::size_t m = bounds.size() - 1;
  const std::size_t shards = static_cast<std::size_t>(std::max(1, num_shards));
  // Cut k (1..shards-1): the boundary nearest to k/shards of the frames (the earlier on a tie),
  // after the previous cut and, while there are scenes enough, leaving one per later shard.
  std::vector<std::size_t> cut = {0};
  for (std::size_t k = 1; k < shards; ++k) {
    const double target = static_cast<double>(n) * static_cast<double>(k) / static_cast<double>(shards);
    std::size_t lo = cut.back(), hi = m;
    if (m >= shards) lo = cut.back() + 1, hi = m - (shards - k);
    std::size_t best = lo;
    for (std::size_t i = lo; i <= hi; ++i) {
      if (std::abs(static_cast<double>(bounds[i]) - target) < std::abs(static_cast<double>(bounds[best]) - target)) best = i;
    }
    cut.push_back(best);
  }
  cut.push_back(m);
  const std::size_t s = static_cast<std::size_t>(std::clamp(shard, 0, num_shards - 1));
  return {bounds[cut[s]], bounds[cut[s + 1]]};
}

util::Result<std::pair<int, int>> ParseShard(const std::string& text) {
  const std::size_t slash = text.find('/');
  int i = -1, n = -1;
  if (slash != std::string::npos) {
    try {
      std::size_t used_i = 0, used_n = 0;
      i = std::stoi(text.substr(0, slash), &used_i);
      n = std::stoi(text.substr(slash + 1), &used_n);
      if (used_i != slash || used_n != text.size() - slash - 1) i = -1;
    } catch (const std::exception&) {
      i = -1;
    }
  }
  if (i < 0 || n < 1 || i >= n) {
    return util::InvalidArgument("--shard: expected I/N with 0 <= I < N (e.g. 0/4), got '" + text + "'");
  }
  return std::pair<int, int>{i, n};
}

namespace {

nlohmann::json CountsJson(const std::vector<std::pair<std::string, int>>& counts) {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& [reason, n] : counts) j.push_back({reason, n});
  return j;
}

std::vector<std::pair<std::string, int>> CountsFromJson(const nlohmann::json& j) {
  std::vector<std::pair<std::string, int>> counts;
  for (const auto& c : j) counts.emplace_back(c.at(0).get<std::string>(), c.at(1).get<int>());
  return counts;
}

// Counts added up over runs, most common first (stable: first seen first among equal counts).
void AddCounts(std::vector<std::pair<std::string, int>>& into, const std::vector<std::pair<std::string, int>>& more) {
  for (const auto& [reason, n] : more) {
    auto it = std::find_if(into.begin(), into.end(), [&r = reason](const auto& c) { return c.first == r; });
    if (it == into.end()) {
      into.emplace_back(reason, n);
    } else {
      it->second += n;
    }
  }
  std::stable_sort(into.begin(), into.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
}

}  // namespace

nlohmann::json RunToJson(const pipeline::ExperimentReport& run) {
  nlohmann::json voters = nlohmann::json::array();
  for (const pipeline::VoterResults& v : run.voters) {
    nlohmann::json results = nlohmann::json::array(), keypoints = nlohmann::json::array();
    for (const io::BopResult& r : v.results) {
      const Eigen::Matrix3d& rot = r.cam_from_obj.rotation;
      const Eigen::Vector3d& t = r.cam_from_obj.translation;
      results.push_back({r.scene_id, r.im_id, r.obj_id, r.score,
                         {rot(0, 0), rot(0, 1), rot(0, 2), rot(1, 0), rot(1, 1), rot(1, 2), rot(2, 0), rot(2, 1), rot(2, 2)},
                         {t.x(), t.y(), t.z()}, r.time_s});
    }
    for (const Points3d& k : v.keypoints) keypoints.push_back(std::vector<double>(k.data(), k.data() + k.size()));
    voters.push_back({{"voter", v.voter}, {"results", results}, {"keypoints", keypoints}, {"vote_ms", v.vote_ms},
                      {"failed_objects", v.failed_objects}, {"failures", CountsJson(v.failures)}});
  }
  nlohmann::json images = nlohmann::json::array(), stages = nlohmann::json::array();
  for (const auto& [scene, im] : run.images) images.push_back({scene, im});
  for (const auto& [stage, ms] : run.stage_times.Samples()) stages.push_back({stage, ms});
  return {{"frames", run.frames},   {"refused_frames", run.refused_frames}, {"refusals", CountsJson(run.refusals)},
          {"images", images},       {"voters", voters},                     {"stage_ms", stages},
          {"has_center", run.has_center}};
}

util::Result<pipeline::ExperimentReport> RunFromJson(const nlohmann::json& j) {
  pipeline::ExperimentReport run;
  try {
    run.frames = j.at("frames").get<std::size_t>();
    run.refused_frames = j.at("refused_frames").get<std::size_t>();
    run.refusals = CountsFromJson(j.at("refusals"));
    for (const auto& im : j.at("images")) run.images.emplace_back(im.at(0).get<int>(), im.at(1).get<int>());
    for (const auto& jv : j.at("voters")) {
      pipeline::VoterResults v;
      v.voter = jv.at("voter").get<std::string>();
      for (const auto& jr : jv.at("results")) {
        io::BopResult r;
        r.scene_id = jr.at(0).get<int>();
        r.im_id = jr.at(1).get<int>();
        r.obj_id = jr.at(2).get<int>();
        r.score = jr.at(3).get<double>();
        for (int e = 0; e < 9; ++e) r.cam_from_obj.rotation(e / 3, e % 3) = jr.at(4).at(e).get<double>();
        for (int e = 0; e < 3; ++e) r.cam_from_obj.translation(e) = jr.at(5).at(e).get<double>();
        r.time_s = jr.at(6).get<double>();
        v.results.push_back(r);
      }
      for (const auto& jk : jv.at("keypoints")) {
        const std::vector<double> flat = jk.get<std::vector<double>>();
        if (flat.size() % 3 != 0) return util::ParseError("voters[].keypoints: expected x, y, z triples");
        v.keypoints.push_back(Eigen::Map<const Points3d>(flat.data(), static_cast<Eigen::Index>(flat.size() / 3), 3));
      }
      v.vote_ms = jv.at("vote_ms").get<std::vector<double>>();
      v.failed_objects = jv.at("failed_objects").get<int>();
      v.failures = CountsFromJson(jv.at("failures"));
      if (v.keypoints.size() != v.results.size() || v.vote_ms.size() != v.results.size()) {
        return util::ParseError("voters[]: results, keypoints and vote_ms must have the same length");
      }
      run.voters.push_back(std::move(v));
    }
    for (const auto& st : j.at("stage_ms")) {
      const std::string stage = st.at(0).get<std::string>();
      for (double ms : st.at(1).get<std::vector<double>>()) run.stage_times.Add({{stage, ms}});
    }
    run.has_center = j.at("has_center").get<bool>();
  } catch (const std::exception& e) {
    return util::ParseError(std::string("run: ") + e.what());
  }
  return run;
}

pipeline::ExperimentReport MergeRuns(const std::vector<pipeline::ExperimentReport>& runs) {
  pipeline::ExperimentReport merged;
  bool center_known = false;
  for (const pipeline::ExperimentReport& run : runs) {
    merged.frames += run.frames;
    merged.refused_frames += run.refused_frames;
    AddCounts(merged.refusals, run.refusals);
    merged.images.insert(merged.images.end(), run.images.begin(), run.images.end());
    // The first shard that ran a frame says whether the fields have the center (as one process).
    if (!center_known && run.frames > run.refused_frames) {
      merged.has_center = run.has_center;
      center_known = true;
    }
    if (merged.voters.empty()) {
      for (const pipeline::VoterResults& v : run.voters) merged.voters.push_back({v.voter, {}, {}, {}, 0, {}});
    }
    for (std::size_t i = 0; i < run.voters.size() && i < merged.voters.size(); ++i) {
      pipeline::VoterResults& into = merged.voters[i];
      const pipeline::VoterResults& v = run.voters[i];
      into.results.insert(into.results.end(), v.results.begin(), v.results.end());
      into.keypoints.insert(into.keypoints.end(), v.keypoints.begin(), v.keypoints.end());
      into.vote_ms.insert(into.vote_ms.end(), v.vote_ms.begin(), v.vote_ms.end());
      into.failed_objects += v.failed_objects;
      AddCounts(into.failures, v.failures);
    }
    for (const auto& [stage, ms] : run.stage_times.Samples()) {
      for (double m : ms) merged.stage_times.Add({{stage, m}});
    }
  }
  return merged;
}

}  // namespace posevote::apps
