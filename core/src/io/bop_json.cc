// BOP JSON values (rotations, translations in millimetres, cam_K) and the dataset-level files
// camera[_TYPE].json and models_info.json, read in a dataset or on their own (io/bop.h).
#include "posevote/io/bop.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string_view>
#include <system_error>
#include <utility>

#include "bop_internal.h"
#include "json_file.h"
#include "posevote/util/strings.h"

namespace posevote::io {

using bop_internal::DescribeIds;
using bop_internal::Exists;
using bop_internal::ParseCamera;
using bop_internal::ParseId;
using bop_internal::ParseModelsInfo;
using bop_internal::ReadCamK;
using bop_internal::ReadPositive;
using bop_internal::ReadRotation;
using bop_internal::ReadTranslationMm;
using bop_internal::kMetresPerMillimetre;
using bop_internal::kRotationTolerance;

namespace {

// One models_info.json entry.
void ParseModelInfo(const json& entry, const KeyPath& key, const JsonChecker& check, BopModelInfo& info) {
  if (!check.IsObject(entry, key)) return;
  if (ReadPositive(check, entry, key, "diameter", info.diameter_m)) info.diameter_m *= kMetresPerMillimetre;
  constexpr std::string_view kAxes[3] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) {
    double value = 0;
    if (check.NumberMember(entry, key, "min_" + std::string(kAxes[a]), value))
      info.min_m[a] = value * kMetresPerMillimetre;
    if (check.NumberMember(entry, key, "size_" + std::string(kAxes[a]), value)) {
      info.size_m[a] = value * kMetresPerMillimetre;
    }
  }
  if (const json* list = check.Member(entry, key, "symmetries_discrete", false)) {
    const KeyPath list_key = key.Member("symmetries_discrete");
    for (std::size_t i = 0; check.IsArray(*list, list_key) && i < list->size(); ++i) {
      double m[16];
      const KeyPath item_key = list_key.Index(i);
      if (!check.Numbers((*list)[i], item_key, 16, m)) continue;
      geometry::Rigid3d symmetry;
      symmetry.rotation = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(m).topLeftCorner<3, 3>();
      symmetry.translation = Eigen::Vector3d(m[3], m[7], m[11]) * kMetresPerMillimetre;
      const double error =
          (symmetry.rotation.transpose() * symmetry.rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
      if (m[12] != 0 || m[13] != 0 || m[14] != 0 || m[15] != 1 || error > kRotationTolerance) {
        check.Fail(item_key, "expected a rigid 4×4 transform (row-major, last row 0 0 0 1)",
                   StatusCode::kInvalidArgument);
        continue;
      }
      info.symmetries_discrete.push_back(symmetry);
    }
  }
  if (const json* list = check.Member(entry, key, "symmetries_continuous", false)) {
    const KeyPath list_key = key.Member("symmetries_continuous");
    for (std::size_t i = 0; check.IsArray(*list, list_key) && i < list->size(); ++i) {
      const KeyPath item_key = list_key.Index(i);
      BopContinuousSymmetry symmetry;
      const bool ok = check.NumbersMember((*list)[i], item_key, "axis", 3, symmetry.axis.data()) &&
                      check.NumbersMember((*list)[i], item_key, "offset", 3, symmetry.offset_m.data());
      if (!ok) continue;
      if (!(symmetry.axis.norm() > 0)) {
        check.Fail(item_key.Member("axis"), "the axis must not be zero", StatusCode::kInvalidArgument);
        continue;
      }
      symmetry.offset_m *= kMetresPerMillimetre;
      info.symmetries_continuous.push_back(symmetry);
    }
  }
  if (const json* source = check.Member(entry, key, "posevote_source", false)) {
    if (source->is_string()) {
      info.posevote_source = source->get<std::string>();
    } else {
      check.Fail(key.Member("posevote_source"), "expected a string, got " + internal::DescribeJson(*source));
    }
  }
}

util::Result<BopCamera> CameraFromJson(Checked<json> root, const std::string& file) {
  if (!root.ok()) return root.status();
  const auto read = [&]() -> util::Result<BopCamera> {
    std::vector<FileProblem> problems;
    BopCamera camera;
    ParseCamera(*root, JsonChecker(file, problems), camera);
    if (!problems.empty()) return problems.front().ToStatus();
    return camera;
  };
  return internal::CatchOutOfMemory(file, "reading the camera", read);
}

util::Result<std::map<int, BopModelInfo>> ModelsInfoFromJson(Checked<json> root, const std::string& file) {
  if (!root.ok()) return root.status();
  const auto read = [&]() -> util::Result<std::map<int, BopModelInfo>> {
    std::vector<FileProblem> problems;
    std::map<int, BopModelInfo> models;
    ParseModelsInfo(*root, JsonChecker(file, problems), models, problems);
    if (!problems.empty()) return problems.front().ToStatus();
    return models;
  };
  return internal::CatchOutOfMemory(file, "reading the models", read);
}

}  // namespace

namespace bop_internal {

// A JSON key or folder name that is a non-negative decimal integer (a BOP id), or -1.
int ParseId(std::string_view text) {
  if (text.empty() || text.size() > 9 ||
      !std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return -1;
  }
  return static_cast<int>(*internal::ParseInt(text));
}

bool Exists(const fs::path& path) {
  std::error_code ec;
  return fs::exists(path, ec);
}

// "1..15" for a contiguous range, else the ids (at most 12 of them).
std::string DescribeIds(const std::map<int, BopModelInfo>& models) {
  if (models.empty()) return "none";
  const int first = models.begin()->first;
  const int last = models.rbegin()->first;
  if (static_cast<std::size_t>(last - first + 1) == models.size()) {
    return first == last ? std::to_string(first) : std::to_string(first) + ".." + std::to_string(last);
  }
  std::vector<std::string> ids;
  for (const auto& [id, info] : models) {
    if (ids.size() == 12) {
      ids.push_back("...");
      break;
    }
    ids.push_back(std::to_string(id));
  }
  return util::Join(ids, ", ");
}

// A 3×3 row-major rotation from 9 numbers; a problem when it is not a rotation.
bool ReadRotation(const JsonChecker& check, const json& object, const KeyPath& key, std::string_view name,
                  Eigen::Matrix3d& rotation) {
  double values[9];
  if (!check.NumbersMember(object, key, name, 9, values)) return false;
  rotation = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(values);
  const double error = (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (error > kRotationTolerance || rotation.determinant() < 0) {
    check.Fail(key.Member(name),
               "not a rotation matrix (max |RᵀR − I| = " + internal::FormatDouble(error) +
                   ", det = " + internal::FormatDouble(rotation.determinant()) + ")",
               StatusCode::kInvalidArgument);
    return false;
  }
  return true;
}

// A translation from 3 numbers in mm, returned in metres.
bool ReadTranslationMm(const JsonChecker& check, const json& object, const KeyPath& key, std::string_view name,
                       Eigen::Vector3d& translation_m) {
  double values[3];
  if (!check.NumbersMember(object, key, name, 3, values)) return false;
  translation_m = Eigen::Vector3d(values[0], values[1], values[2]) * kMetresPerMillimetre;
  return true;
}

// A number that must be > 0.
bool ReadPositive(const JsonChecker& check, const json& object, const KeyPath& key, std::string_view name,
                  double& out) {
  if (!check.NumberMember(object, key, name, out)) return false;
  if (out > 0) return true;
  check.Fail(key.Member(name), "must be positive, got " + internal::FormatDouble(out), StatusCode::kInvalidArgument);
  return false;
}

// Fills fx, fy, cx, cy from a pinhole matrix [fx 0 cx; 0 fy cy; 0 0 1] (row-major 9 numbers).
bool ReadCamK(const JsonChecker& check, const json& object, const KeyPath& key, geometry::CameraIntrinsics& camera) {
  double k[9];
  if (!check.NumbersMember(object, key, "cam_K", 9, k)) return false;
  if (k[1] != 0 || k[3] != 0 || k[6] != 0 || k[7] != 0 || k[8] != 1) {
    check.Fail(key.Member("cam_K"), "expected a pinhole matrix [fx, 0, cx, 0, fy, cy, 0, 0, 1]",
               StatusCode::kInvalidArgument);
    return false;
  }
  if (!(k[0] > 0) || !(k[4] > 0)) {
    check.Fail(key.Member("cam_K"), "focal lengths must be positive", StatusCode::kInvalidArgument);
    return false;
  }
  camera.fx = k[0];
  camera.cx = k[2];
  camera.fy = k[4];
  camera.cy = k[5];
  return true;
}

// camera[_TYPE].json: {cx, cy, fx, fy, width, height, depth_scale} (or cam_K instead of fx...).
void ParseCamera(const json& root, const JsonChecker& check, BopCamera& camera) {
  const KeyPath top;
  if (!check.IsObject(root, top)) return;
  geometry::CameraIntrinsics& k = camera.intrinsics;
  if (root.contains("cam_K")) {
    ReadCamK(check, root, top, k);
  } else {
    ReadPositive(check, root, top, "fx", k.fx);
    ReadPositive(check, root, top, "fy", k.fy);
    check.NumberMember(root, top, "cx", k.cx);
    check.NumberMember(root, top, "cy", k.cy);
  }
  for (auto [name, size] : {std::pair{"width", &k.width}, std::pair{"height", &k.height}}) {
    if (check.IntMember(root, top, name, *size) && *size <= 0) {
      check.Fail(top.Member(name), "must be positive, got " + std::to_string(*size), StatusCode::kInvalidArgument);
    }
  }
  if (root.contains("depth_scale")) {
    double scale = 0;
    if (ReadPositive(check, root, top, "depth_scale", scale)) camera.depth_scale = scale;
  }
}

void ParseModelsInfo(const json& root, const JsonChecker& check, std::map<int, BopModelInfo>& models,
                     std::vector<FileProblem>& problems) {
  const KeyPath top;
  if (!check.IsObject(root, top)) return;
  for (const auto& [name, entry] : root.items()) {
    const KeyPath key = KeyPath::Quoted(name);
    const int obj_id = ParseId(name);
    if (obj_id <= 0) {
      check.Fail(key, "expected an object id (a positive integer) as the key");
      continue;
    }
    const std::size_t before = problems.size();
    BopModelInfo info;
    info.obj_id = obj_id;
    ParseModelInfo(entry, key, check, info);
    if (problems.size() == before) models.emplace(obj_id, std::move(info));
  }
}

}  // namespace bop_internal

util::Result<BopCamera> ParseBopCamera(std::string_view text, const std::string& file) {
  return CameraFromJson(internal::ParseJsonText(text, file), file);
}

util::Result<BopCamera> ReadBopCamera(const fs::path& path) {
  return CameraFromJson(internal::LoadJsonFile(path), path.string());
}

util::Result<std::map<int, BopModelInfo>> ParseBopModelsInfo(std::string_view text, const std::string& file) {
  return ModelsInfoFromJson(internal::ParseJsonText(text, file), file);
}

util::Result<std::map<int, BopModelInfo>> ReadBopModelsInfo(const fs::path& path) {
  return ModelsInfoFromJson(internal::LoadJsonFile(path), path.string());
}

}  // namespace posevote::io
