#include "overlay.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <sstream>
#include <tuple>

#include <opencv2/imgproc.hpp>

#include "posevote/eval/bop_errors.h"

namespace posevote::apps {

namespace {

const cv::Scalar kCorrect(80, 220, 80), kMiss(60, 60, 235), kUnscored(230, 200, 40);  // BGR
const cv::Scalar kVoted(0, 230, 255), kTrue(255, 160, 0), kLink(255, 255, 255);
const cv::Scalar kPanel(40, 40, 40), kText(235, 235, 235), kDimText(170, 170, 170);

cv::Scalar VerdictColour(int verdict) { return verdict < 0 ? kUnscored : verdict == 1 ? kCorrect : kMiss; }

std::string VerdictWord(int verdict) { return verdict < 0 ? "not scored" : verdict == 1 ? "HIT" : "MISS"; }

// Camera-frame point → pixel of the upscaled image (pixel centres at integers in both, as
// cv::resize maps them: x' = (x + 0.5)·s − 0.5). False behind the camera.
bool ProjectScaled(const geometry::CameraIntrinsics& k, const Eigen::Vector3d& x, double scale, cv::Point2d& uv) {
  if (x.z() <= 1e-6) return false;
  uv = {(k.fx * x.x() / x.z() + k.cx + 0.5) * scale - 0.5, (k.fy * x.y() / x.z() + k.cy + 0.5) * scale - 0.5};
  return true;
}

void Text(cv::Mat& img, const std::string& text, cv::Point at, double size, const cv::Scalar& colour, int weight = 1) {
  cv::putText(img, text, at, cv::FONT_HERSHEY_SIMPLEX, size, colour, weight, cv::LINE_AA);
}

// Monospaced text (one glyph per cell), so that FormatTable's aligned columns stay aligned.
void MonoText(cv::Mat& img, const std::string& line, cv::Point at, const cv::Scalar& colour, int pitch) {
  for (std::size_t i = 0; i < line.size(); ++i) {
    if (line[i] == ' ') continue;
    cv::putText(img, std::string(1, line[i]), {at.x + static_cast<int>(i) * pitch, at.y}, cv::FONT_HERSHEY_PLAIN, 1.0,
                colour, 1, cv::LINE_AA);
  }
}

// The ground-truth instance of `obj_id` nearest to `t` (several instances of one object).
const pipeline::ObjectGroundTruth* NearestTruth(const pipeline::Frame& frame, int obj_id, const Eigen::Vector3d& t) {
  const pipeline::ObjectGroundTruth* best = nullptr;
  double best_d = std::numeric_limits<double>::infinity();
  for (const auto& gt : frame.ground_truth) {
    if (gt.obj_id != obj_id) continue;
    const double d = (gt.cam_from_obj.translation - t).norm();
    if (d < best_d) best = &gt, best_d = d;
  }
  return best;
}

}  // namespace

std::vector<OverlayMark> OverlayMarks(const KeptFrames::Kept& kept, std::size_t voter,
                                      const pipeline::VoterResults& results, const eval::EvaluationReport& report) {
  std::set<std::tuple<int, int, int>> targets;
  for (const eval::InstanceScore& s : report.instance_scores) targets.insert({s.scene_id, s.im_id, s.obj_id});
  std::vector<OverlayMark> marks;
  for (const pipeline::PoseEstimate& p : kept.outcome.poses[voter]) {
    OverlayMark mark;
    if (p.status.ok() && targets.count({kept.outcome.scene_id, kept.outcome.im_id, p.obj_id}) > 0) {
      mark.verdict = 0;
      for (std::size_t r = 0; r < results.results.size(); ++r) {
        const io::BopResult& b = results.results[r];
        if (b.scene_id != kept.outcome.scene_id || b.im_id != kept.outcome.im_id || b.obj_id != p.obj_id ||
            b.cam_from_obj.translation != p.cam_from_obj.translation) {
          continue;
        }
        // The instance the scorer matched it to; for a miss, the object's only instance in the
        // image when there is one (the scorer's figures are those of its assigned estimate).
        const eval::InstanceScore* instance = nullptr;
        int same_object = 0;
        for (const eval::InstanceScore& s : report.instance_scores) {
          if (s.add_or_adds_result == static_cast<int>(r)) instance = &s;
          if (s.scene_id == b.scene_id && s.im_id == b.im_id && s.obj_id == b.obj_id) {
            ++same_object;
            if (instance == nullptr && same_object == 1) instance = &s;
          }
        }
        if (instance != nullptr && (instance->add_or_adds_result == static_cast<int>(r) || same_object == 1)) {
          mark.verdict = instance->add_or_adds_result == static_cast<int>(r) && instance->add_or_adds_correct ? 1 : 0;
          if (std::isfinite(instance->add_or_adds_m)) mark.add_or_adds_mm = 1e3 * instance->add_or_adds_m;
          if (std::isfinite(instance->keypoint_error_m)) mark.keypoint_error_mm = 1e3 * instance->keypoint_error_m;
        }
      }
    }
    marks.push_back(mark);
  }
  return marks;
}

cv::Mat DrawOverlay(const pipeline::Frame& frame, const std::vector<pipeline::PoseEstimate>& estimates,
                    const std::vector<OverlayMark>& marks, const pipeline::ObjectSet& objects,
                    const std::string& caption, int min_width) {
  cv::Mat bgr;
  cv::cvtColor(frame.rgb, bgr, cv::COLOR_RGB2BGR);
  const int scale_i = std::max(1, (min_width + bgr.cols - 1) / std::max(1, bgr.cols));
  const double scale = scale_i;
  cv::Mat big;
  cv::resize(bgr, big, {}, scale, scale, cv::INTER_LINEAR);
  big *= 0.7;  // dimmed, so that the marks stand out
  const auto& k = frame.camera;

  // Drawn estimates, for the panel: index, label lines, colour, the object's origin in `big`.
  struct Row {
    std::vector<std::string> lines;
    cv::Scalar colour;
    bool has_origin = false;
    cv::Point2d origin;
  };
  std::vector<Row> rows;
  for (std::size_t e = 0; e < estimates.size(); ++e) {
    const pipeline::PoseEstimate& est = estimates[e];
    const auto model = objects.find(est.obj_id);
    const OverlayMark mark = e < marks.size() ? marks[e] : OverlayMark{};
    const std::string name = model != objects.end() ? model->second.name : "obj " + std::to_string(est.obj_id);
    Row row;
    row.colour = est.status.ok() ? VerdictColour(mark.verdict) : kDimText;
    const std::string number = std::to_string(rows.size() + 1);
    if (!est.status.ok() || model == objects.end()) {
      row.lines = {number + "  " + name + ": no pose", "   " + est.status.message().substr(0, 40)};
      rows.push_back(row);
      continue;
    }
    std::string figures;
    if (std::isfinite(mark.add_or_adds_mm)) figures += "ADD(-S) " + Fixed(mark.add_or_adds_mm, 1) + " mm";
    if (std::isfinite(mark.keypoint_error_mm)) {
      figures += std::string(figures.empty() ? "" : ", ") + "kp err " + Fixed(mark.keypoint_error_mm, 1) + " mm";
    }
    row.lines = {number + "  " + name + "  " + VerdictWord(mark.verdict), "   " + figures};

    const Points3f& v = model->second.vertices;
    const int step = std::max<int>(1, static_cast<int>(v.rows()) / 1500);
    for (int i = 0; i < v.rows(); i += step) {
      cv::Point2d uv;
      if (ProjectScaled(k, est.cam_from_obj * Eigen::Vector3d(v.row(i).cast<double>().transpose()), scale, uv)) {
        cv::circle(big, uv, 1, row.colour, cv::FILLED);
      }
    }
    if (ProjectScaled(k, est.cam_from_obj.translation, scale, row.origin)) {
      row.has_origin = true;
      const double axis = 0.5 * model->second.radius;
      const cv::Scalar axis_colour[3] = {{0, 0, 255}, {0, 255, 0}, {255, 0, 0}};  // x red, y green, z blue (BGR)
      for (int a = 0; a < 3; ++a) {
        cv::Point2d tip;
        if (ProjectScaled(k, est.cam_from_obj * (axis * Eigen::Vector3d::Unit(a)), scale, tip)) {
          cv::line(big, row.origin, tip, axis_colour[a], 2, cv::LINE_AA);
        }
      }
    }
    // Voted keypoints joined to the true ones of the nearest instance (same field order: the K
    // keypoints, then the center).
    const Points3d& voted = est.keypoints.positions;
    const pipeline::ObjectGroundTruth* gt = NearestTruth(frame, est.obj_id, est.cam_from_obj.translation);
    // A symmetric object's true keypoints: those of the symmetric pose nearest the voted ones, as
    // the scorer's keypoint error takes them.
    Points3d truth;
    if (gt != nullptr) {
      const Points3d fields = model->second.FieldPoints(voted.rows() > model->second.keypoints.rows());
      truth = model->second.symmetric && voted.rows() == fields.rows()
                  ? eval::NearestSymmetricFields(voted, gt->cam_from_obj, fields, model->second.symmetries).fields
                  : gt->cam_from_obj.Apply(fields);
    }
    for (int f = 0; f < voted.rows(); ++f) {
      cv::Point2d p, q;
      const bool p_ok = ProjectScaled(k, voted.row(f).transpose(), scale, p);
      const bool q_ok = f < truth.rows() && ProjectScaled(k, truth.row(f).transpose(), scale, q);
      if (p_ok && q_ok) cv::line(big, p, q, kLink, 1, cv::LINE_AA);
      if (q_ok) cv::circle(big, q, 6, kTrue, 2, cv::LINE_AA);
      if (p_ok) cv::drawMarker(big, p, kVoted, cv::MARKER_CROSS, 14, 2, cv::LINE_AA);
    }
    rows.push_back(row);
  }

  // Layout: header band, the image, the panel to the right.
  const int header = 40, panel_w = 380, row_h = 46, legend_h = 150;
  const int height = header + std::max(big.rows, 30 + static_cast<int>(rows.size()) * row_h + legend_h);
  cv::Mat canvas(height, big.cols + panel_w, CV_8UC3, kPanel);
  big.copyTo(canvas(cv::Rect(0, header, big.cols, big.rows)));
  Text(canvas, caption, {12, 27}, 0.65, kText);
  const int px = big.cols + 16;
  int y = header + 28;
  for (const Row& row : rows) {
    cv::circle(canvas, {px + 4, y - 5}, 5, row.colour, cv::FILLED, cv::LINE_AA);
    Text(canvas, row.lines[0], {px + 16, y}, 0.55, row.colour, 1);
    if (row.lines.size() > 1) Text(canvas, row.lines[1], {px + 16, y + 19}, 0.47, kText);
    if (row.has_origin) {
      // Leader line from the label to the object's origin.
      cv::line(canvas, {px - 4, y - 5}, cv::Point2d(row.origin.x, row.origin.y + header), row.colour, 1, cv::LINE_AA);
    }
    y += row_h;
  }
  if (rows.empty()) Text(canvas, "no object estimated", {px, y}, 0.55, kText);
  // Legend.
  int ly = height - legend_h + 14;
  const auto legend = [&](const std::string& text, auto&& symbol) {
    symbol(cv::Point(px + 8, ly - 5));
    Text(canvas, text, {px + 26, ly}, 0.47, kText);
    ly += 22;
  };
  legend("correct pose: ADD(-S) < 0.1 d", [&](cv::Point c) { cv::circle(canvas, c, 5, kCorrect, cv::FILLED); });
  legend("wrong pose (miss)", [&](cv::Point c) { cv::circle(canvas, c, 5, kMiss, cv::FILLED); });
  legend("not scored (no target / no pose)", [&](cv::Point c) { cv::circle(canvas, c, 5, kUnscored, cv::FILLED); });
  legend("voted keypoint", [&](cv::Point c) { cv::drawMarker(canvas, c, kVoted, cv::MARKER_CROSS, 14, 2); });
  legend("true keypoint; white line: its error", [&](cv::Point c) { cv::circle(canvas, c, 6, kTrue, 2, cv::LINE_AA); });
  legend("axes x, y, z: red, green, blue", [&](cv::Point c) {
    cv::line(canvas, c + cv::Point(-6, 0), c + cv::Point(6, 0), cv::Scalar(0, 0, 255), 2);
  });
  return canvas;
}

cv::Mat DrawSummarySheet(const std::string& title, const std::vector<std::string>& column_titles,
                         const std::vector<std::vector<cv::Mat>>& tiles, const std::string& table, int max_tile_width) {
  std::size_t columns = column_titles.size();
  for (const auto& row : tiles) columns = std::max(columns, row.size());
  // Shrink every tile to the same width (the widest, at most max_tile_width).
  int tile_w = 0;
  for (const auto& row : tiles) {
    for (const cv::Mat& t : row) tile_w = std::max(tile_w, t.cols);
  }
  tile_w = std::max(1, std::min(tile_w, max_tile_width));
  std::vector<std::vector<cv::Mat>> fitted(tiles.size());
  std::vector<int> row_h(tiles.size(), 0);
  for (std::size_t r = 0; r < tiles.size(); ++r) {
    for (const cv::Mat& t : tiles[r]) {
      cv::Mat f = t;
      if (!t.empty() && t.cols != tile_w) {
        cv::resize(t, f, {tile_w, std::max(1, t.rows * tile_w / t.cols)}, 0, 0, cv::INTER_AREA);
      }
      row_h[r] = std::max(row_h[r], f.rows);
      fitted[r].push_back(f);
    }
  }
  std::vector<std::string> lines;
  std::istringstream is(table);
  std::size_t longest = 0;
  for (std::string line; std::getline(is, line);) {
    longest = std::max(longest, line.size());
    lines.push_back(line);
  }
  const int gap = 8, title_h = 44, column_h = columns > 0 && !column_titles.empty() ? 28 : 0, pitch = 10, line_h = 18;
  const int grid_w = static_cast<int>(columns) * (tile_w + gap) + gap;
  const int width = std::max(grid_w, static_cast<int>(longest) * pitch + 2 * gap);
  int height = title_h + column_h;
  for (int h : row_h) height += h + gap;
  height += static_cast<int>(lines.size()) * line_h + 2 * gap;
  cv::Mat sheet(height, width, CV_8UC3, kPanel);
  Text(sheet, title, {gap + 4, 30}, 0.75, kText, 2);
  for (std::size_t c = 0; c < column_titles.size(); ++c) {
    Text(sheet, column_titles[c], {gap + static_cast<int>(c) * (tile_w + gap) + 4, title_h + 20}, 0.6, kText);
  }
  int y = title_h + column_h;
  for (std::size_t r = 0; r < fitted.size(); ++r) {
    for (std::size_t c = 0; c < fitted[r].size(); ++c) {
      const cv::Mat& f = fitted[r][c];
      if (f.empty()) continue;
      f.copyTo(sheet(cv::Rect(gap + static_cast<int>(c) * (tile_w + gap), y, f.cols, f.rows)));
    }
    y += row_h[r] + gap;
  }
  y += gap + 10;
  for (const std::string& line : lines) {
    MonoText(sheet, line, {gap + 4, y}, kText, pitch);
    y += line_h;
  }
  return sheet;
}

}  // namespace posevote::apps
