// Overlay pictures of estimated poses that a person can read (eval --overlays, run --out, demo):
// the frame upscaled to at least 640 px wide, every label and the legend in bands outside the
// image, each voted keypoint joined to its true keypoint; and demo's summary sheet.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "experiment.h"
#include "posevote/eval/evaluation.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/pipeline/types.h"

namespace posevote::apps {

// What the scorer said of one estimate (eval::EvaluateBopResults).
struct OverlayMark {
  int verdict = -1;  // 1 correct (ADD(-S) < 0.1 d as the scorer matched it), 0 a miss, −1 not scored
  double add_or_adds_mm = std::numeric_limits<double>::quiet_NaN();   // NaN: not known
  double keypoint_error_mm = std::numeric_limits<double>::quiet_NaN();
};

// The marks of voter `voter`'s estimates of a kept frame: an estimate is found among the voter's
// results by scene, image, object and translation, and its figures are those of the ground-truth
// instance the scorer matched it to. An estimate of a target object that the scorer matched to no
// instance is a miss; one of no target (or a failed estimate) is not scored.
std::vector<OverlayMark> OverlayMarks(const KeptFrames::Kept& kept, std::size_t voter,
                                      const pipeline::VoterResults& results, const eval::EvaluationReport& report);

// The frame's RGB upscaled by the smallest integer factor that makes it at least `min_width` px
// wide, with, per estimate: the posed model points (green: correct, red: a miss, cyan: not
// scored), the object's axes, the voted keypoints (yellow crosses) joined by a white line to the
// true keypoints of the nearest ground-truth instance of the object (blue circles). A header band
// holds `caption`; a panel to the right lists each estimate (number, object, verdict, ADD(-S),
// keypoint error) with a leader line to the object, and the legend. `marks` may be empty (nothing
// scored). BGR, for WritePng.
cv::Mat DrawOverlay(const pipeline::Frame& frame, const std::vector<pipeline::PoseEstimate>& estimates,
                    const std::vector<OverlayMark>& marks, const pipeline::ObjectSet& objects,
                    const std::string& caption, int min_width = 640);

// One picture of many: `tiles[r][c]` (BGR, any sizes) in a grid under `title`, each column headed
// by `column_titles[c]`, and `table` (lines of monospaced text, e.g. FormatTable's) below the
// grid. Tiles wider than `max_tile_width` are shrunk to it.
cv::Mat DrawSummarySheet(const std::string& title, const std::vector<std::string>& column_titles,
                         const std::vector<std::vector<cv::Mat>>& tiles, const std::string& table,
                         int max_tile_width = 720);

}  // namespace posevote::apps
