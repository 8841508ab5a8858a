#include "posevote/io/keypoints.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <string_view>
#include <vector>

#include "json_file.h"
#include "text_file.h"

namespace posevote::io {

namespace {

using internal::FormatDouble;
using nlohmann::json;

std::string JsonRow(const Eigen::Vector3d& v) {
  return "[" + FormatDouble(v.x()) + ", " + FormatDouble(v.y()) + ", " + FormatDouble(v.z()) + "]";
}

}  // namespace

util::Status WriteKeypointsJson(const std::filesystem::path& path, const KeypointSet& keypoints) {
  if (!keypoints.center.allFinite() || !keypoints.keypoints.allFinite()) {
    return util::InvalidArgument(path.string() + ": keypoints and center must be finite");
  }
  std::string text = "{\n  \"obj_id\": " + std::to_string(keypoints.obj_id) + ",\n  \"units\": \"m\",\n";
  text += "  \"method\": " + json(keypoints.method).dump() + ",\n";
  text += "  \"first\": " + json(keypoints.first).dump() + ",\n";
  text += "  \"center\": " + JsonRow(keypoints.center) + ",\n  \"keypoints\": [";
  for (Eigen::Index k = 0; k < keypoints.keypoints.rows(); ++k) {
    text += std::string(k == 0 ? "\n" : ",\n") + "    " + JsonRow(keypoints.keypoints.row(k).transpose());
  }
  text += "\n  ]\n}\n";
  return internal::WriteFileBytes(path, text);
}

util::Result<KeypointSet> ReadKeypointsJson(const std::filesystem::path& path) {
  internal::Checked<std::string> bytes = internal::ReadFileBytes(path);
  if (!bytes.ok()) return bytes.status();
  return ParseKeypointsJson(*bytes, path.string());
}

namespace {
util::Result<KeypointSet> KeypointsFromJson(internal::Checked<json>& root, const std::string& file);
}  // namespace

util::Result<KeypointSet> ParseKeypointsJson(std::string_view text, const std::string& file) {
  internal::Checked<json> root = internal::ParseJsonText(text, file);
  if (!root.ok()) return root.status();
  return internal::CatchOutOfMemory(file, "reading the keypoints", [&] { return KeypointsFromJson(root, file); });
}

namespace {

util::Result<KeypointSet> KeypointsFromJson(internal::Checked<json>& root, const std::string& file) {
  std::vector<internal::FileProblem> problems;
  const internal::JsonChecker check(file, problems);
  const auto first_problem = [&problems] { return problems.front().ToStatus(); };
  const internal::KeyPath top;
  if (!check.IsObject(*root, top)) return first_problem();

  KeypointSet result;
  double scale = 1.0;
  if (const json* units = check.Member(*root, top, "units", false)) {
    if (*units == "m") {
      scale = 1.0;
    } else if (*units == "mm") {
      scale = 0.001;
    } else {
      check.Fail(top.Member("units"), "expected \"m\" or \"mm\", got " + units->dump(),
                 util::StatusCode::kInvalidArgument);
    }
  }
  for (const char* name : {"method", "first"}) {
    const json* value = check.Member(*root, top, name, false);
    if (value == nullptr) continue;
    if (!value->is_string()) {
      check.Fail(top.Member(name), "expected a string, got " + internal::DescribeJson(*value));
    } else {
      (std::string_view(name) == "method" ? result.method : result.first) = value->get<std::string>();
    }
  }
  check.IntMember(*root, top, "obj_id", result.obj_id);
  check.NumbersMember(*root, top, "center", 3, result.center.data());
  if (const json* rows = check.Member(*root, top, "keypoints", true)) {
    const internal::KeyPath rows_key = top.Member("keypoints");
    if (check.IsArray(*rows, rows_key)) {
      if (rows->empty()) check.Fail(rows_key, "expected at least one keypoint, got an empty array");
      result.keypoints.resize(static_cast<Eigen::Index>(rows->size()), 3);
      for (std::size_t k = 0; k < rows->size(); ++k) {
        Eigen::Vector3d row;
        if (check.Numbers((*rows)[k], rows_key.Index(k), 3, row.data())) {
          result.keypoints.row(static_cast<Eigen::Index>(k)) = row.transpose();
        }
      }
    }
  }
  if (!problems.empty()) return first_problem();
  result.center *= scale;
  result.keypoints *= scale;
  if (!result.center.allFinite() || !result.keypoints.allFinite()) {
    return internal::FileError(util::StatusCode::kInvalidArgument, file, 0,
                               "a keypoint or the center is too large to represent")
        .ToStatus();
  }
  return result;
}

util::Status CheckScale(const std::string& file, double scale_to_m) {
  if (std::isfinite(scale_to_m) && scale_to_m > 0) return util::Status::Ok();
  return util::InvalidArgument(file + ": scale_to_m must be finite and positive, got " + FormatDouble(scale_to_m));
}

}  // namespace

util::Result<Points3d> ReadKeypointsText(const std::filesystem::path& path, double scale_to_m) {
  const std::string file = path.string();
  PV_RETURN_IF_ERROR(CheckScale(file, scale_to_m));
  internal::Checked<std::string> bytes = internal::ReadFileBytes(path);
  if (!bytes.ok()) return bytes.status();
  return ParseKeypointsText(*bytes, file, scale_to_m);
}

util::Result<Points3d> ParseKeypointsText(std::string_view text, const std::string& file, double scale_to_m) {
  PV_RETURN_IF_ERROR(CheckScale(file, scale_to_m));
  std::vector<Eigen::Vector3d> rows;
  const std::vector<std::string_view> lines = internal::SplitLines(text);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const int line_number = static_cast<int>(i) + 1;
    std::string line(lines[i]);
    for (char& c : line) {
      if (c == ',') c = ' ';
    }
    const std::vector<std::string_view> fields = internal::SplitWhitespace(line);
    if (fields.empty() || fields[0].front() == '#') continue;
    if (fields.size() != 3) {
      return internal::FileError(util::StatusCode::kParseError, file, line_number,
                                 "expected 3 numbers (x y z), got " + std::to_string(fields.size()) + " values")
          .ToStatus();
    }
    Eigen::Vector3d row;
    for (int c = 0; c < 3; ++c) {
      const std::optional<double> value = internal::ParseDouble(fields[static_cast<std::size_t>(c)]);
      const int column = static_cast<int>(fields[static_cast<std::size_t>(c)].data() - line.data()) + 1;
      if (!value || !std::isfinite(*value)) {
        return internal::FileProblem::At(value ? util::StatusCode::kInvalidArgument : util::StatusCode::kParseError,
                                         file, line_number, column, "",
                                         (value ? "non-finite value '" : "not a number: '") +
                                             std::string(fields[static_cast<std::size_t>(c)]) + "'")
            .ToStatus();
      }
      row[c] = *value * scale_to_m;
    }
    rows.push_back(row);
  }
  if (rows.empty()) return internal::FileError(util::StatusCode::kParseError, file, 0, "no keypoint rows").ToStatus();
  Points3d points(static_cast<Eigen::Index>(rows.size()), 3);
  for (std::size_t k = 0; k < rows.size(); ++k) points.row(static_cast<Eigen::Index>(k)) = rows[k].transpose();
  return points;
}

}  // namespace posevote::io
