#include "posevote/io/bop_writer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <system_error>
#include <tuple>
#include <utility>

#include "posevote/geometry/mesh.h"
#include "posevote/util/check.h"
#include "text_file.h"

namespace posevote::io {
namespace fs = std::filesystem;
using internal::FormatDouble;
using internal::FormatScaledDouble;

namespace {

// Millimetre text of a metre value.
std::string Mm(double metres) { return FormatScaledDouble(metres, 3); }

std::string Quote(const std::string& key) { return "\"" + key + "\""; }

template <typename Format>
std::string List(int count, const Format& format) {
  std::string text = "[";
  for (int i = 0; i < count; ++i) text += (i == 0 ? "" : ", ") + format(i);
  return text + "]";
}

std::string RotationText(const Eigen::Matrix3d& r) {
  return List(9, [&r](int i) { return FormatDouble(r(i / 3, i % 3)); });
}
std::string TranslationMmText(const Eigen::Vector3d& t) {
  return List(3, [&t](int i) { return Mm(t[i]); });
}
std::string BoxText(const std::array<int, 4>& box) {
  return List(4, [&box](int i) { return std::to_string(box[i]); });
}

// {"KEY": VALUE, ...} with one member per line.
std::string ObjectPerLine(const std::vector<std::pair<std::string, std::string>>& members) {
  std::string text = "{";
  for (std::size_t i = 0; i < members.size(); ++i) {
    text += (i == 0 ? "\n  " : ",\n  ") + Quote(members[i].first) + ": " + members[i].second;
  }
  return text + (members.empty() ? "}\n" : "\n}\n");
}

util::Status MakeDirs(const fs::path& path) {
  std::error_code ec;
  fs::create_directories(path, ec);
  if (ec) return util::IoError(path.string() + ": cannot create folder: " + ec.message());
  return util::Status::Ok();
}

// Encoded in memory, then written atomically (a temporary renamed into place).
util::Status WritePng(const fs::path& path, const cv::Mat& image) {
  std::vector<std::uint8_t> png;
  try {
    if (!cv::imencode(".png", image, png, {cv::IMWRITE_PNG_COMPRESSION, 3})) {
      return util::IoError(path.string() + ": cannot encode PNG");
    }
  } catch (const cv::Exception& e) {
    return util::IoError(path.string() + ": cannot encode PNG: " + e.what());
  }
  return internal::WriteFileBytes(path, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

util::Status WriteMask(const fs::path& path, const cv::Mat& mask) {
  cv::Mat binary = mask != 0;  // 0 or 255
  return WritePng(path, binary);
}

// [min x, min y, max − min, max − min] of the non-zero pixels, shifted by −offset.
std::array<int, 4> BoundingBox(const cv::Mat& mask, const cv::Point& offset, int* count) {
  int min_x = std::numeric_limits<int>::max(), min_y = min_x, max_x = -1, max_y = -1, n = 0;
  for (int r = 0; r < mask.rows; ++r) {
    const auto* row = mask.ptr<std::uint8_t>(r);
    for (int c = 0; c < mask.cols; ++c) {
      if (row[c] == 0) continue;
      ++n;
      min_x = std::min(min_x, c);
      max_x = std::max(max_x, c);
      min_y = std::min(min_y, r);
      max_y = std::max(max_y, r);
    }
  }
  if (count != nullptr) *count = n;
  if (n == 0) return {-1, -1, -1, -1};
  return {min_x - offset.x, min_y - offset.y, max_x - min_x, max_y - min_y};
}

}  // namespace

util::Status WriteBopCamera(const fs::path& path, const BopCamera& camera) {
  const geometry::CameraIntrinsics& k = camera.intrinsics;
  if (!(k.fx > 0) || !(k.fy > 0) || k.width <= 0 || k.height <= 0 || !std::isfinite(k.cx) || !std::isfinite(k.cy)) {
    return util::InvalidArgument(path.string() + ": camera needs positive fx, fy, width, height and finite cx, cy");
  }
  std::vector<std::pair<std::string, std::string>> members = {
      {"cx", FormatDouble(k.cx)}, {"cy", FormatDouble(k.cy)}};
  if (camera.depth_scale) {
    if (!(*camera.depth_scale > 0)) return util::InvalidArgument(path.string() + ": depth_scale must be positive");
    members.emplace_back("depth_scale", FormatDouble(*camera.depth_scale));
  }
  members.insert(members.end(), {{"fx", FormatDouble(k.fx)},
                                 {"fy", FormatDouble(k.fy)},
                                 {"height", std::to_string(k.height)},
                                 {"width", std::to_string(k.width)}});
  return internal::WriteFileBytes(path, ObjectPerLine(members));
}

BopModelInfo ComputeBopModelInfo(int obj_id, const Points3f& vertices_m) {
  const geometry::ModelInfo stats = geometry::ComputeModelInfo(vertices_m);
  BopModelInfo info;
  info.obj_id = obj_id;
  info.diameter_m = stats.diameter;
  info.min_m = stats.bbox_min;
  info.size_m = stats.bbox_max - stats.bbox_min;
  return info;
}

util::Status WriteBopModelsInfo(const fs::path& path, const std::map<int, BopModelInfo>& infos) {
  std::vector<std::pair<std::string, std::string>> members;
  for (const auto& [obj_id, info] : infos) {
    if (obj_id < 0 || info.obj_id != obj_id) {
      return util::InvalidArgument(path.string() + ": entry " + std::to_string(obj_id) + " has obj_id " +
                                   std::to_string(info.obj_id));
    }
    if (!(info.diameter_m > 0)) {
      return util::InvalidArgument(path.string() + ": object " + std::to_string(obj_id) + ": diameter must be positive");
    }
    std::string text = "{\"diameter\": " + Mm(info.diameter_m);
    const char* axes = "xyz";
    for (int a = 0; a < 3; ++a) text += ", \"min_" + std::string(1, axes[a]) + "\": " + Mm(info.min_m[a]);
    for (int a = 0; a < 3; ++a) text += ", \"size_" + std::string(1, axes[a]) + "\": " + Mm(info.size_m[a]);
    if (!info.symmetries_continuous.empty()) {
      text += ", \"symmetries_continuous\": " +
              List(static_cast<int>(info.symmetries_continuous.size()), [&info = info](int i) {
                const BopContinuousSymmetry& s = info.symmetries_continuous[i];
                return "{\"axis\": " + List(3, [&s](int j) { return FormatDouble(s.axis[j]); }) +
                       ", \"offset\": " + TranslationMmText(s.offset_m) + "}";
              });
    }
    if (!info.symmetries_discrete.empty()) {
      text += ", \"symmetries_discrete\": " +
              List(static_cast<int>(info.symmetries_discrete.size()), [&info = info](int i) {
                const geometry::Rigid3d& s = info.symmetries_discrete[i];
                return List(16, [&s](int j) {
                  const int r = j / 4, c = j % 4;
                  if (r == 3) return std::string(c == 3 ? "1" : "0");
                  return c == 3 ? Mm(s.translation[r]) : FormatDouble(s.rotation(r, c));
                });
              });
    }
    if (!info.posevote_source.empty()) text += ", \"posevote_source\": " + nlohmann::json(info.posevote_source).dump();
    members.emplace_back(std::to_string(obj_id), text + "}");
  }
  return internal::WriteFileBytes(path, ObjectPerLine(members));
}

util::Status WriteBopModel(const fs::path& models_dir, int obj_id, const MeshData& mesh_m, const cv::Mat& texture_rgb) {
  if (obj_id < 0) return util::InvalidArgument("WriteBopModel: negative object id " + std::to_string(obj_id));
  PV_RETURN_IF_ERROR(MakeDirs(models_dir));
  PV_RETURN_IF_ERROR(WritePly(models_dir / ("obj_" + BopId(obj_id) + ".ply"), mesh_m, PlyFormat::kAscii, 1000.0));
  if (!mesh_m.texture_file.empty() && !texture_rgb.empty()) {
    if (texture_rgb.type() != CV_8UC3) {
      return util::InvalidArgument("WriteBopModel: object " + std::to_string(obj_id) + ": texture must be CV_8UC3");
    }
    cv::Mat bgr;
    cv::cvtColor(texture_rgb, bgr, cv::COLOR_RGB2BGR);
    PV_RETURN_IF_ERROR(WritePng(models_dir / mesh_m.texture_file, bgr));
  }
  return util::Status::Ok();
}

std::vector<BopTarget> ComputeBopTargets(const std::vector<BopImageInfo>& images, double min_visib_fract) {
  std::vector<BopTarget> targets;
  for (const BopImageInfo& image : images) {
    std::map<int, int> counts;
    for (const BopGroundTruth& gt : image.ground_truth) {
      int& count = counts[gt.obj_id];
      if (!gt.info || gt.info->visib_fract >= min_visib_fract) ++count;
    }
    for (const auto& [obj_id, count] : counts) {
      if (count > 0) targets.push_back({image.scene_id, image.im_id, obj_id, count});
    }
  }
  std::sort(targets.begin(), targets.end(), [](const BopTarget& a, const BopTarget& b) {
    return std::tie(a.scene_id, a.im_id, a.obj_id) < std::tie(b.scene_id, b.im_id, b.obj_id);
  });
  return targets;
}

util::Status WriteBopTargets(const fs::path& path, const std::vector<BopTarget>& targets) {
  std::string text = "[";
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const BopTarget& t = targets[i];
    text += std::string(i == 0 ? "\n  " : ",\n  ") + "{\"im_id\": " + std::to_string(t.im_id) +
            ", \"inst_count\": " + std::to_string(t.inst_count) + ", \"obj_id\": " + std::to_string(t.obj_id) +
            ", \"scene_id\": " + std::to_string(t.scene_id) + "}";
  }
  text += targets.empty() ? "]\n" : "\n]\n";
  return internal::WriteFileBytes(path, text);
}

cv::Mat EstimateVisibleMaskBop19(const cv::Mat& depth_test_m, const cv::Mat& depth_gt_m,
                                 const geometry::CameraIntrinsics& camera, double delta_m) {
  PV_CHECK(depth_test_m.type() == CV_32FC1 && depth_gt_m.type() == CV_32FC1);
  PV_CHECK(depth_test_m.size() == depth_gt_m.size());
  cv::Mat visible(depth_gt_m.size(), CV_8UC1, cv::Scalar(0));
  const auto delta = static_cast<float>(delta_m);
  for (int v = 0; v < depth_gt_m.rows; ++v) {
    const float* test = depth_test_m.ptr<float>(v);
    const float* gt = depth_gt_m.ptr<float>(v);
    auto* out = visible.ptr<std::uint8_t>(v);
    const double y = (v - camera.cy) / camera.fy;
    for (int u = 0; u < depth_gt_m.cols; ++u) {
      if (!(gt[u] > 0)) continue;
      const double x = (u - camera.cx) / camera.fx;
      const double ray = std::sqrt(x * x + y * y + 1);
      const auto dist_gt = static_cast<float>(gt[u] * ray);
      const auto dist_test = static_cast<float>(test[u] * ray);
      if (test[u] == 0 || dist_gt - dist_test <= delta) out[u] = 255;
    }
  }
  return visible;
}

BopGtInfo ComputeBopGtInfo(const cv::Mat& silhouette_canvas, const cv::Point& image_offset, const cv::Mat& visible_mask,
                           const cv::Mat& depth_test) {
  PV_CHECK(silhouette_canvas.type() == CV_8UC1 && visible_mask.type() == CV_8UC1 && depth_test.channels() == 1);
  PV_CHECK(visible_mask.size() == depth_test.size());
  const cv::Rect image_rect(image_offset, visible_mask.size());
  PV_CHECK((image_rect & cv::Rect(0, 0, silhouette_canvas.cols, silhouette_canvas.rows)) == image_rect);
  BopGtInfo info;
  info.bbox_obj = BoundingBox(silhouette_canvas, image_offset, &info.px_count_all);
  info.bbox_visib = BoundingBox(visible_mask, {0, 0}, &info.px_count_visib);
  const cv::Mat inside = silhouette_canvas(image_rect);
  cv::Mat depth;
  depth_test.convertTo(depth, CV_64F);
  for (int r = 0; r < inside.rows; ++r) {
    const auto* s = inside.ptr<std::uint8_t>(r);
    const double* d = depth.ptr<double>(r);
    for (int c = 0; c < inside.cols; ++c) info.px_count_valid += (s[c] != 0 && d[c] > 0) ? 1 : 0;
  }
  info.visib_fract = info.px_count_all > 0 ? static_cast<double>(info.px_count_visib) / info.px_count_all : 0.0;
  return info;
}

cv::Mat DepthToBopPng(const cv::Mat& depth_m, double depth_scale) {
  PV_CHECK(depth_m.type() == CV_32FC1 && depth_scale > 0);
  cv::Mat png(depth_m.size(), CV_16UC1);
  const double units_per_m = 1000.0 / depth_scale;
  for (int r = 0; r < depth_m.rows; ++r) {
    const float* in = depth_m.ptr<float>(r);
    auto* out = png.ptr<std::uint16_t>(r);
    for (int c = 0; c < depth_m.cols; ++c) {
      const double value = std::round(in[c] * units_per_m);
      out[c] = (value > 0 && value <= 65535) ? static_cast<std::uint16_t>(value) : 0;
    }
  }
  return png;
}

util::Result<BopSceneWriter> BopSceneWriter::Create(const fs::path& root, const std::string& split, int scene_id) {
  if (scene_id < 0) return util::InvalidArgument("BopSceneWriter: negative scene id " + std::to_string(scene_id));
  if (split.empty()) return util::InvalidArgument("BopSceneWriter: empty split name");
  const fs::path path = root / split / BopId(scene_id);
  PV_RETURN_IF_ERROR(MakeDirs(path));
  return BopSceneWriter(path);
}

util::Status BopSceneWriter::AddImage(const BopImageInfo& info, const BopImageData& data) {
  const std::string where = (path_ / "rgb" / (BopId(info.im_id) + ".png")).string() + ": ";
  if (info.im_id < 0 || images_.count(info.im_id) != 0) {
    return util::InvalidArgument(where + "image id " + std::to_string(info.im_id) + " is negative or repeated");
  }
  if (!(info.camera.fx > 0) || !(info.camera.fy > 0)) return util::InvalidArgument(where + "focal lengths must be positive");
  if (!(info.depth_scale > 0)) return util::InvalidArgument(where + "depth_scale must be positive");
  if (data.rgb.type() != CV_8UC3 && data.rgb.type() != CV_8UC1) {
    return util::InvalidArgument(where + "rgb must be CV_8UC3 or CV_8UC1");
  }
  const cv::Size size = data.rgb.size();
  if (!data.depth.empty() && (data.depth.type() != CV_16UC1 || data.depth.size() != size)) {
    return util::InvalidArgument(where + "depth must be CV_16UC1 of the rgb size");
  }
  const std::size_t num_gt = info.ground_truth.size();
  for (const auto* masks : {&data.masks, &data.masks_visib}) {
    if (!masks->empty() && masks->size() != num_gt) {
      return util::InvalidArgument(where + std::to_string(masks->size()) + " masks for " + std::to_string(num_gt) +
                                   " ground-truth instances");
    }
    for (const cv::Mat& mask : *masks) {
      if (mask.type() != CV_8UC1 || mask.size() != size) {
        return util::InvalidArgument(where + "masks must be CV_8UC1 of the rgb size");
      }
    }
  }
  const auto with_info = std::count_if(info.ground_truth.begin(), info.ground_truth.end(),
                                       [](const BopGroundTruth& gt) { return gt.info.has_value(); });
  if (with_info != 0 && static_cast<std::size_t>(with_info) != num_gt) {
    return util::InvalidArgument(where + "gt info on some instances only");
  }

  const std::string stem = BopId(info.im_id);
  if (data.rgb.channels() == 3) {
    PV_RETURN_IF_ERROR(MakeDirs(path_ / "rgb"));
    cv::Mat bgr;
    cv::cvtColor(data.rgb, bgr, cv::COLOR_RGB2BGR);
    PV_RETURN_IF_ERROR(WritePng(path_ / "rgb" / (stem + ".png"), bgr));
  } else {
    PV_RETURN_IF_ERROR(MakeDirs(path_ / "gray"));
    PV_RETURN_IF_ERROR(WritePng(path_ / "gray" / (stem + ".png"), data.rgb));
  }
  if (!data.depth.empty()) {
    PV_RETURN_IF_ERROR(MakeDirs(path_ / "depth"));
    PV_RETURN_IF_ERROR(WritePng(path_ / "depth" / (stem + ".png"), data.depth));
  }
  for (auto [dir, masks] : {std::pair{"mask", &data.masks}, std::pair{"mask_visib", &data.masks_visib}}) {
    if (masks->empty()) continue;
    PV_RETURN_IF_ERROR(MakeDirs(path_ / dir));
    for (std::size_t g = 0; g < masks->size(); ++g) {
      PV_RETURN_IF_ERROR(WriteMask(path_ / dir / (stem + "_" + BopId(static_cast<int>(g)) + ".png"), (*masks)[g]));
    }
  }
  BopImageInfo& kept = images_[info.im_id];
  kept = info;
  kept.camera.width = size.width;
  kept.camera.height = size.height;
  return util::Status::Ok();
}

util::Status BopSceneWriter::Finish() const {
  std::vector<std::pair<std::string, std::string>> camera, gt, gt_info;
  bool any_info = false;
  for (const auto& [im_id, info] : images_) {
    const geometry::CameraIntrinsics& k = info.camera;
    std::string cam = "{\"cam_K\": [" + FormatDouble(k.fx) + ", 0, " + FormatDouble(k.cx) + ", 0, " +
                      FormatDouble(k.fy) + ", " + FormatDouble(k.cy) + ", 0, 0, 1]";
    if (info.cam_from_world) {
      cam += ", \"cam_R_w2c\": " + RotationText(info.cam_from_world->rotation) +
             ", \"cam_t_w2c\": " + TranslationMmText(info.cam_from_world->translation);
    }
    cam += ", \"depth_scale\": " + FormatDouble(info.depth_scale) + "}";
    camera.emplace_back(std::to_string(im_id), cam);

    gt.emplace_back(std::to_string(im_id), List(static_cast<int>(info.ground_truth.size()), [&info = info](int g) {
                      const BopGroundTruth& item = info.ground_truth[g];
                      return "{\"cam_R_m2c\": " + RotationText(item.cam_from_obj.rotation) +
                             ", \"cam_t_m2c\": " + TranslationMmText(item.cam_from_obj.translation) +
                             ", \"obj_id\": " + std::to_string(item.obj_id) + "}";
                    }));
    const bool has_info = !info.ground_truth.empty() && info.ground_truth.front().info.has_value();
    any_info = any_info || has_info;
    gt_info.emplace_back(std::to_string(im_id), List(static_cast<int>(info.ground_truth.size()), [&info = info](int g) {
                           const BopGtInfo& i = info.ground_truth[g].info.value_or(BopGtInfo{});
                           return "{\"bbox_obj\": " + BoxText(i.bbox_obj) + ", \"bbox_visib\": " + BoxText(i.bbox_visib) +
                                  ", \"px_count_all\": " + std::to_string(i.px_count_all) +
                                  ", \"px_count_valid\": " + std::to_string(i.px_count_valid) +
                                  ", \"px_count_visib\": " + std::to_string(i.px_count_visib) +
                                  ", \"visib_fract\": " + FormatDouble(i.visib_fract) + "}";
                         }));
  }
  if (any_info) {
    for (const auto& [im_id, info] : images_) {
      if (!info.ground_truth.empty() && !info.ground_truth.front().info) {
        return util::InvalidArgument((path_ / "scene_gt_info.json").string() + ": image " + std::to_string(im_id) +
                                     " has no gt info while others have");
      }
    }
  }
  PV_RETURN_IF_ERROR(internal::WriteFileBytes(path_ / "scene_camera.json", ObjectPerLine(camera)));
  PV_RETURN_IF_ERROR(internal::WriteFileBytes(path_ / "scene_gt.json", ObjectPerLine(gt)));
  if (any_info) PV_RETURN_IF_ERROR(internal::WriteFileBytes(path_ / "scene_gt_info.json", ObjectPerLine(gt_info)));
  return util::Status::Ok();
}

}  // namespace posevote::io
