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

// Projects a camera-frame point; false when it is behind the camera.
bool Project(const geometry::CameraIntrinsics& k, const Eigen::Vector3d& x, cv::Point2d& uv) {
  if (x.z() <= 1e-6) return false;
  uv = {k.fx * x.x() / x.z() + k.cx, k.fy * x.y() / x.z() + k.cy};
  return true;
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
  out.pipeline = pipeline::Pipeline::Compose(loaded->options, ctx.registry, diagnostics);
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

std::vector<int> Verdicts(const KeptFrames::Kept& kept, std::size_t voter, const pipeline::VoterResults& results,
                          const eval::EvaluationReport& report) {
  std::set<int> correct;
  std::set<std::tuple<int, int, int>> targets;
  for (const eval::InstanceScore& s : report.instance_scores) {
    if (s.add_or_adds_correct && s.add_or_adds_result >= 0) correct.insert(s.add_or_adds_result);
    targets.insert({s.scene_id, s.im_id, s.obj_id});
  }
  std::vector<int> out;
  for (const pipeline::PoseEstimate& p : kept.outcome.poses[voter]) {
    int verdict = -1;
    if (p.status.ok() && targets.count({kept.outcome.scene_id, kept.outcome.im_id, p.obj_id}) > 0) {
      verdict = 0;
      for (std::size_t r = 0; r < results.results.size(); ++r) {
        const io::BopResult& b = results.results[r];
        if (b.scene_id == kept.outcome.scene_id && b.im_id == kept.outcome.im_id && b.obj_id == p.obj_id &&
            b.cam_from_obj.translation == p.cam_from_obj.translation && correct.count(static_cast<int>(r)) > 0) {
          verdict = 1;
        }
      }
    }
    out.push_back(verdict);
  }
  return out;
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
  const Points3d true_fields = truth->cam_from_obj.Apply(m.FieldPoints(has_center));
  if (true_fields.rows() == estimate.keypoints.positions.rows()) {
    s.keypoint_error_mm = 1e3 * (estimate.keypoints.positions - true_fields).rowwise().norm().mean();
  }
  s.add_s_mm = 1e3 * eval::AddSError(m.vertices, estimate.cam_from_obj, truth->cam_from_obj);
  const double add_or_adds = eval::AddOrAddSError(m.vertices, estimate.cam_from_obj, truth->cam_from_obj, m.symmetric);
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

cv::Mat DrawOverlay(const pipeline::Frame& frame, const std::vector<pipeline::PoseEstimate>& estimates,
                    const std::vector<int>& verdicts, const pipeline::ObjectSet& objects, const std::string& caption) {
  cv::Mat bgr;
  cv::cvtColor(frame.rgb, bgr, cv::COLOR_RGB2BGR);
  cv::Mat dim = bgr * 0.6;
  bgr = dim;
  const auto& k = frame.camera;
  for (std::size_t e = 0; e < estimates.size(); ++e) {
    const auto& est = estimates[e];
    auto model = objects.find(est.obj_id);
    if (model == objects.end() || !est.status.ok()) continue;
    const bool scored = e < verdicts.size() && verdicts[e] >= 0;
    const bool correct = scored && verdicts[e] == 1;
    const cv::Scalar colour = !scored ? cv::Scalar(230, 200, 40) : correct ? cv::Scalar(80, 220, 80) : cv::Scalar(60, 60, 230);
    const Points3f& v = model->second.vertices;
    const int step = std::max<int>(1, static_cast<int>(v.rows()) / 800);
    for (int i = 0; i < v.rows(); i += step) {
      cv::Point2d uv;
      if (Project(k, est.cam_from_obj * Eigen::Vector3d(v.row(i).cast<double>().transpose()), uv)) {
        cv::circle(bgr, uv, 1, colour, cv::FILLED);
      }
    }
    cv::Point2d origin;
    if (Project(k, est.cam_from_obj.translation, origin)) {
      const double axis = 0.5 * model->second.radius;
      const cv::Scalar axis_colour[3] = {{0, 0, 255}, {0, 255, 0}, {255, 0, 0}};  // x red, y green, z blue (BGR)
      for (int a = 0; a < 3; ++a) {
        cv::Point2d tip;
        if (Project(k, est.cam_from_obj * (axis * Eigen::Vector3d::Unit(a)), tip)) {
          cv::line(bgr, origin, tip, axis_colour[a], 2, cv::LINE_AA);
        }
      }
      cv::putText(bgr, model->second.name + (!scored ? "" : correct ? " ok" : " miss"), origin + cv::Point2d(8, -8),
                  cv::FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv::LINE_AA);
    }
    for (int f = 0; f < est.keypoints.positions.rows(); ++f) {
      cv::Point2d uv;
      if (Project(k, est.keypoints.positions.row(f).transpose(), uv)) {
        cv::drawMarker(bgr, uv, cv::Scalar(0, 230, 255), cv::MARKER_CROSS, 10, 2);
      }
    }
    for (const auto& gt : frame.ground_truth) {
      if (gt.obj_id != est.obj_id) continue;
      const Points3d fields = gt.cam_from_obj.Apply(model->second.FieldPoints(true));
      for (int f = 0; f < fields.rows(); ++f) {
        cv::Point2d uv;
        if (Project(k, fields.row(f).transpose(), uv)) cv::circle(bgr, uv, 4, cv::Scalar(255, 160, 0), 1, cv::LINE_AA);
      }
    }
  }
  cv::putText(bgr, caption, {10, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return bgr;
}

}  // namespace posevote::apps
