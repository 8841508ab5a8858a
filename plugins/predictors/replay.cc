#include "predictors/replay.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "posevote/io/bop.h"
#include "posevote/io/npy.h"

namespace posevote::predictors {

namespace {

// The arrays of one replay file, each checked with an error naming the file and the array.
class ReplayFile {
 public:
  explicit ReplayFile(const io::NpzFile& npz) : npz_(npz) {}

  util::Status Error(const std::string& array, const std::string& why) const {
    return util::InvalidArgument(npz_.path + ": array '" + array + "': " + why);
  }

  // The array `name` of the given rank with dims[a] >= 0 checked (−1: any), float or integer.
  util::Result<const io::NpyArray*> Get(const std::string& name, std::vector<std::int64_t> dims, bool floating,
                                        const std::string& expected, bool optional = false) const {
    const io::NpyArray* a = npz_.Find(name);
    if (a == nullptr) {
      if (optional) return static_cast<const io::NpyArray*>(nullptr);
      return util::InvalidArgument(npz_.path + ": no array '" + name + "' (expected " + expected +
                                   "; the file has: " + npz_.Names() + ")");
    }
    bool ok = a->shape.size() == dims.size();
    for (std::size_t i = 0; ok && i < dims.size(); ++i) ok = dims[i] < 0 || a->shape[i] == dims[i];
    if (!ok) return Error(name, "expected " + expected + ", got shape " + a->ShapeText());
    if (a->is_float() != floating) {
      return Error(name, std::string("expected ") + (floating ? "float32 or float64" : "an integer type") + ", got " +
                             std::string(io::NpyDTypeName(a->dtype)));
    }
    return a;
  }

  // A 0-d (or one-element) integer.
  util::Result<std::int64_t> Scalar(const std::string& name) const {
    const io::NpyArray* a = npz_.Find(name);
    if (a == nullptr) return util::InvalidArgument(npz_.path + ": no array '" + name + "' (expected an integer scalar)");
    if (a->is_float() || a->numel() != 1 || a->shape.size() > 1) {
      return Error(name, "expected an integer scalar, got " + std::string(io::NpyDTypeName(a->dtype)) + " of shape " +
                             a->ShapeText());
    }
    return a->Integer(0);
  }

  // Rows [0, rows) × 3 of a float array starting at element `first`, finite.
  util::Result<Points3f> Rows3(const io::NpyArray& a, const std::string& name, std::int64_t first, std::int64_t rows) const {
    Points3f out(rows, 3);
    for (std::int64_t i = 0; i < rows; ++i) {
      for (int d = 0; d < 3; ++d) {
        const double v = a.Real(first + i * 3 + d);
        if (!std::isfinite(v)) return Error(name, "element " + std::to_string(first / 3 + i) + " is not finite");
        out(i, d) = static_cast<float>(v);
      }
    }
    return out;
  }

 private:
  const io::NpzFile& npz_;
};

}  // namespace

config::OptionsSchema<ReplayPredictor::Options> ReplayPredictor::Schema() {
  config::OptionsSchema<Options> s;
  s.Add("dir", &Options::dir)
      .Help("folder of the replay files DIR/SCENE/IMAGE.npz; empty: ROOT/SPLIT/SCENE/replay/IMAGE.npz");
  s.Add("center", &Options::center).Help("replay the center field (the files' ctr_offsets)");
  s.Add("directions_only", &Options::directions_only).Help("the offsets are directions only (unit vectors)");
  return s;
}

std::vector<std::string> ReplayPredictor::Provides() const {
  std::vector<std::string> p = {std::string(plugin::capability::kLabels), std::string(plugin::capability::kOffsets),
                                std::string(plugin::capability::kConfidence)};
  if (options_.center) p.emplace_back(plugin::capability::kCenter);
  if (!options_.directions_only) p.emplace_back(plugin::capability::kOffsetMagnitude);
  return p;
}

util::Result<std::filesystem::path> ReplayPredictor::FileOf(const pipeline::Frame& frame) const {
  if (frame.scene_id < 0 || frame.im_id < 0 || (options_.dir.empty() && frame.scene_dir.empty())) {
    return util::FailedPrecondition("predictor/replay reads the files of a BOP split's frames; frame '" +
                                    frame.frame_id + "' is not one (no scene folder or ids)");
  }
  const std::string image = io::BopId(frame.im_id) + ".npz";
  if (options_.dir.empty()) return frame.scene_dir / "replay" / image;
  return std::filesystem::path(options_.dir) / io::BopId(frame.scene_id) / image;
}

util::Result<pipeline::FieldPrediction> ReplayPredictor::Predict(const pipeline::Frame& frame,
                                                                 const pipeline::Observation& /*observation*/,
                                                                 const pipeline::ObjectSet& /*objects*/) const {
  auto path = FileOf(frame);
  if (!path.ok()) return path.status();
  auto npz = io::ReadNpz(*path);
  if (!npz.ok()) return npz.status();
  const ReplayFile file(*npz);

  // The frame it was written for.
  for (const auto& [name, id] : {std::pair{"scene_id", frame.scene_id}, std::pair{"im_id", frame.im_id}}) {
    auto value = file.Scalar(name);
    if (!value.ok()) return value.status();
    if (*value != id) {
      return file.Error(name, "is " + std::to_string(*value) + ", the frame's is " + std::to_string(id) +
                                  " (a file written for another frame)");
    }
  }

  pipeline::FieldPrediction out;
  auto points = file.Get("points", {-1, 3}, true, "(N, 3) float points, camera frame, metres");
  if (!points.ok()) return points.status();
  const std::int64_t n = (*points)->shape[0];
  if (n == 0) return file.Error("points", "has no points");
  auto xyz = file.Rows3(**points, "points", 0, n);
  if (!xyz.ok()) return xyz.status();
  out.points = std::move(xyz).value();

  // Labels: given, or the arg max of the scores; then class → object id.
  const io::NpyArray* labels = npz->Find("labels");
  const io::NpyArray* scores = npz->Find("label_scores");
  if ((labels == nullptr) == (scores == nullptr)) {
    return util::InvalidArgument(npz->path + ": expected exactly one of 'labels' (N,) and 'label_scores' (N, C); " +
                                 (labels ? "both are" : "neither is") + " there (the file has: " + npz->Names() + ")");
  }
  auto class_ids = file.Get("class_ids", {-1}, false, "(C,) integer object ids", /*optional=*/true);
  if (!class_ids.ok()) return class_ids.status();
  std::vector<int> class_to_obj;
  if (*class_ids != nullptr) {
    for (std::int64_t c = 0; c < (*class_ids)->numel(); ++c) {
      const std::int64_t id = (*class_ids)->Integer(c);
      if (id < 0 || id > std::numeric_limits<int>::max()) return file.Error("class_ids", "object id " + std::to_string(id) + " is negative or too large");
      class_to_obj.push_back(static_cast<int>(id));
    }
  }
  const std::int64_t num_classes = scores ? (scores->shape.size() == 2 ? scores->shape[1] : -1)
                                          : (class_to_obj.empty() ? -1 : static_cast<std::int64_t>(class_to_obj.size()));
  if (!class_to_obj.empty() && num_classes >= 0 && static_cast<std::int64_t>(class_to_obj.size()) != num_classes) {
    return file.Error("class_ids", "has " + std::to_string(class_to_obj.size()) + " entries for " +
                                       std::to_string(num_classes) + " classes");
  }
  std::vector<std::int64_t> classes(static_cast<std::size_t>(n));
  if (labels != nullptr) {
    auto checked = file.Get("labels", {n}, false, "(" + std::to_string(n) + ",) integer labels");
    if (!checked.ok()) return checked.status();
    for (std::int64_t i = 0; i < n; ++i) classes[i] = labels->Integer(i);
  } else {
    auto checked = file.Get("label_scores", {n, -1}, true, "(" + std::to_string(n) + ", C) float label scores");
    if (!checked.ok()) return checked.status();
    if (num_classes < 1) return file.Error("label_scores", "has no classes");
    out.label_scores.resize(static_cast<std::size_t>(n));
    for (std::int64_t i = 0; i < n; ++i) {
      std::int64_t best = 0;
      double best_score = -std::numeric_limits<double>::infinity();
      for (std::int64_t c = 0; c < num_classes; ++c) {
        const double s = scores->Real(i * num_classes + c);
        if (std::isnan(s)) return file.Error("label_scores", "point " + std::to_string(i) + " has a NaN score");
        if (s > best_score) best_score = s, best = c;
      }
      double sum = 0;  // softmax of the chosen class: 1 / Σ exp(s_c − s_best)
      for (std::int64_t c = 0; c < num_classes; ++c) sum += std::exp(scores->Real(i * num_classes + c) - best_score);
      classes[i] = best;
      out.label_scores[i] = static_cast<float>(1.0 / sum);
    }
  }
  out.labels.resize(static_cast<std::size_t>(n));
  for (std::int64_t i = 0; i < n; ++i) {
    const std::int64_t c = classes[i];
    if (c < 0 || (!class_to_obj.empty() && c >= static_cast<std::int64_t>(class_to_obj.size())) ||
        c > std::numeric_limits<int>::max()) {
      return file.Error(labels ? "labels" : "label_scores",
                        "point " + std::to_string(i) + " has class " + std::to_string(c) +
                            (class_to_obj.empty() ? " (expected ≥ 0)"
                                                  : " (expected 0 to " + std::to_string(class_to_obj.size() - 1) + ")"));
    }
    out.labels[i] = class_to_obj.empty() ? static_cast<int>(c) : class_to_obj[static_cast<std::size_t>(c)];
  }

  // Offsets: K keypoint fields, then the center.
  auto kp = file.Get("kp_offsets", {-1, n, 3}, true, "(K, " + std::to_string(n) + ", 3) float keypoint offsets");
  if (!kp.ok()) return kp.status();
  const std::int64_t k = (*kp)->shape[0];
  if (k < 1) return file.Error("kp_offsets", "has no keypoints");
  out.num_keypoints = static_cast<int>(k);
  out.has_center = options_.center;
  out.offsets_have_magnitude = !options_.directions_only;
  for (std::int64_t f = 0; f < k; ++f) {
    auto field = file.Rows3(**kp, "kp_offsets", f * n * 3, n);
    if (!field.ok()) return field.status();
    out.offsets.push_back(std::move(field).value());
  }
  auto ctr = file.Get("ctr_offsets", {n, 3}, true, "(" + std::to_string(n) + ", 3) float center offsets",
                      /*optional=*/!options_.center);
  if (!ctr.ok()) return ctr.status();
  if (options_.center) {
    auto field = file.Rows3(**ctr, "ctr_offsets", 0, n);
    if (!field.ok()) return field.status();
    out.offsets.push_back(std::move(field).value());
  }

  // Confidences of the file's fields (the center's last when it has one); those replayed kept.
  const std::int64_t file_fields = k + (*ctr != nullptr ? 1 : 0);
  auto conf = file.Get("confidences", {file_fields, n}, true,
                       "(" + std::to_string(file_fields) + ", " + std::to_string(n) + ") float confidences, one row per " +
                           (*ctr != nullptr ? "keypoint and the center" : "keypoint"),
                       /*optional=*/true);
  if (!conf.ok()) return conf.status();
  if (*conf != nullptr) {
    for (int f = 0; f < out.num_fields(); ++f) {
      Eigen::VectorXf c(n);
      for (std::int64_t i = 0; i < n; ++i) {
        const double v = (*conf)->Real(f * n + i);
        if (!(v >= 0 && v <= 1)) {
          return file.Error("confidences", "field " + std::to_string(f) + ", point " + std::to_string(i) + ": " +
                                               std::to_string(v) + " is not in [0, 1]");
        }
        c[i] = static_cast<float>(v);
      }
      out.confidences.push_back(std::move(c));
    }
  }
  return out;
}

}  // namespace posevote::predictors
