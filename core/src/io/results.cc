#include "posevote/io/results.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <utility>

#include "text_file.h"

namespace posevote::io {

namespace {

using internal::FormatDouble;
using util::StatusCode;

// Millimetres per metre as a power of ten: the file's t is the struct's translation · 10^3.
constexpr int kMillimetreExponent = 3;

// R of a result must be a rotation: orthonormal (max |RᵀR − I| ≤ tolerance) with det +1.
// bop_toolkit's load_bop_results / check_results_bop19.py only reshape the 9 numbers and check
// nothing; its save_bop_results writes Python's str() of each float (17 significant digits),
// but other writers round R (e.g. "%.6f", "%.4e"). Rounding each entry by at most u moves an
// entry of RᵀR by at most 2·√3·u + 3·u² (a column of R has norm 1, so the absolute values of its
// entries sum to at most √3), so the tolerance is 1e-6 plus that bound, with u half a unit in
// the last decimal place written of the line's largest entry that has two significant digits
// or more (the coarsest rounding of fixed-point and exponent formats alike). Entries with one
// significant digit ("1", "0", "-0.5") are taken as exact: R made only of them is either exact
// or rounded too coarsely to be a rotation.
constexpr double kRotationTolerance = 1e-6;

struct WrittenPrecision {
  int significant_digits = 0;  // "0.0120" → 3 (leading zeros do not count, trailing ones do)
  int decimal_places = 0;      // "0.125" → 3, "1e-05" → 5, "2.5e+3" → 0
};

WrittenPrecision PrecisionOf(std::string_view number) {
  const std::size_t exponent_at = number.find_first_of("eE");
  const std::string_view mantissa = number.substr(0, exponent_at);
  WrittenPrecision precision;
  bool leading = true;
  for (const char c : mantissa) {
    if (c < '0' || c > '9') continue;
    if (c != '0') leading = false;
    if (!leading) ++precision.significant_digits;
  }
  const std::size_t point = mantissa.find('.');
  std::int64_t places = point == std::string_view::npos ? 0 : static_cast<std::int64_t>(mantissa.size() - point - 1);
  if (exponent_at != std::string_view::npos) {
    const std::optional<std::int64_t> exponent = internal::ParseInt(number.substr(exponent_at + 1));
    if (exponent) places -= std::clamp<std::int64_t>(*exponent, -400, 400);
  }
  precision.decimal_places = static_cast<int>(std::clamp<std::int64_t>(places, 0, 17));
  return precision;
}

// Empty when R is a rotation within the tolerance for `decimal_places`; else why it is not.
// `decimal_places`: of the line's largest entry with two significant digits or more; nullopt
// when it has none (R is then taken as written exactly).
std::string RotationProblem(const Eigen::Matrix3d& rotation, std::optional<int> decimal_places) {
  const double u = decimal_places ? 0.5 * std::pow(10.0, -*decimal_places) : 0.0;
  const double tolerance = kRotationTolerance + 2.0 * std::sqrt(3.0) * u + 3.0 * u * u;
  const double deviation = (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = rotation.determinant();
  if (deviation > tolerance) {
    return "not a rotation: RᵀR differs from the identity by " + FormatDouble(deviation) + " (tolerance " +
           FormatDouble(tolerance) +
           (decimal_places ? " for R written with " + std::to_string(*decimal_places) + " decimal places"
                           : std::string(" for R written exactly")) +
           "); det(R) = " + FormatDouble(det);
  }
  if (det < 0) return "not a rotation: det(R) = " + FormatDouble(det) + " (a reflection)";
  return {};
}

bool AllFinite(const BopResult& r) {
  return std::isfinite(r.score) && std::isfinite(r.time_s) && r.cam_from_obj.rotation.allFinite() &&
         r.cam_from_obj.translation.allFinite();
}

using ImageKey = std::pair<int, int>;  // (scene_id, im_id)

std::string ImageName(const ImageKey& image) {
  return "scene " + std::to_string(image.first) + " image " + std::to_string(image.second);
}

}  // namespace

util::Result<std::string> FormatBopResults(const std::vector<BopResult>& results) {
  std::string text = std::string(kBopResultsHeader) + "\n";
  std::map<ImageKey, double> times;
  for (std::size_t i = 0; i < results.size(); ++i) {
    const BopResult& r = results[i];
    if (!AllFinite(r)) return util::InvalidArgument("result " + std::to_string(i) + " has a non-finite number");
    const auto [it, inserted] = times.emplace(ImageKey{r.scene_id, r.im_id}, r.time_s);
    if (!inserted && it->second != r.time_s) {
      return util::InvalidArgument("result " + std::to_string(i) + ": " + ImageName(it->first) + " has times " +
                                   FormatDouble(it->second) + " and " + FormatDouble(r.time_s) +
                                   "; BOP requires one time per image");
    }
    text += std::to_string(r.scene_id) + "," + std::to_string(r.im_id) + "," + std::to_string(r.obj_id) + "," +
            FormatDouble(r.score) + ",";
    for (int k = 0; k < 9; ++k) text += (k == 0 ? "" : " ") + FormatDouble(r.cam_from_obj.rotation(k / 3, k % 3));
    text += ",";
    for (int k = 0; k < 3; ++k) {
      text += (k == 0 ? "" : " ") + internal::FormatScaledDouble(r.cam_from_obj.translation[k], kMillimetreExponent);
    }
    text += "," + FormatDouble(r.time_s) + "\n";
  }
  return text;
}

util::Status WriteBopResults(const std::filesystem::path& path, const std::vector<BopResult>& results) {
  util::Result<std::string> text = FormatBopResults(results);
  if (!text.ok()) return util::InvalidArgument(path.string() + ": " + text.status().message());
  return internal::WriteFileBytes(path, *text);
}

util::Result<std::vector<BopResult>> ReadBopResults(const std::filesystem::path& path) {
  internal::Checked<std::string> bytes = internal::ReadFileBytes(path);
  if (!bytes.ok()) return bytes.status();
  return ParseBopResults(*bytes, path.string());
}

util::Result<std::vector<BopResult>> ParseBopResults(std::string_view text, const std::string& file) {
  const std::vector<std::string_view> lines = internal::SplitLines(text);
  if (lines.empty())
    return internal::FileError(StatusCode::kParseError, file, 0, "empty file (expected the header)").ToStatus();
  if (lines[0] != kBopResultsHeader) {
    return internal::FileError(StatusCode::kParseError, file, 1,
                               "expected the header '" + std::string(kBopResultsHeader) + "', got '" +
                                   std::string(lines[0].substr(0, 80)) + "'")
        .ToStatus();
  }
  std::vector<BopResult> results;
  std::map<ImageKey, std::pair<double, int>> times;  // first time seen per image, and its line
  constexpr std::string_view kFieldNames[7] = {"scene_id", "im_id", "obj_id", "score", "R", "t", "time"};
  for (std::size_t i = 1; i < lines.size(); ++i) {
    const std::string_view line = lines[i];
    const int line_number = static_cast<int>(i) + 1;
    if (internal::SplitWhitespace(line).empty()) continue;
    const auto error = [&](StatusCode code, std::size_t column, std::size_t field, const std::string& message) {
      return internal::FileProblem::At(code, file, line_number, static_cast<int>(column) + 1, "",
                                       "field " + std::string(kFieldNames[field]) + ": " + message)
          .ToStatus();
    };
    std::vector<std::string_view> fields;
    std::vector<std::size_t> columns;  // 0-based start of each field
    for (std::size_t begin = 0;;) {
      const std::size_t comma = line.find(',', begin);
      fields.push_back(line.substr(begin, comma == std::string_view::npos ? std::string_view::npos : comma - begin));
      columns.push_back(begin);
      if (comma == std::string_view::npos) break;
      begin = comma + 1;
    }
    if (fields.size() != 7) {
      return internal::FileError(StatusCode::kParseError, file, line_number,
                                 "expected 7 comma-separated fields (" + std::string(kBopResultsHeader) + "), got " +
                                     std::to_string(fields.size()))
          .ToStatus();
    }
    // Numbers of field f: `count` of them separated by spaces, each × 10^exponent10.
    const auto numbers = [&](std::size_t f, std::size_t count, int exponent10, double* out) -> util::Status {
      const std::vector<std::string_view> parts = internal::SplitWhitespace(fields[f]);
      if (parts.size() != count) {
        return error(StatusCode::kParseError, columns[f], f,
                     "expected " + std::to_string(count) + (count == 1 ? " number" : " numbers") + ", got " +
                         std::to_string(parts.size()));
      }
      for (std::size_t k = 0; k < count; ++k) {
        const std::size_t column = columns[f] + static_cast<std::size_t>(parts[k].data() - fields[f].data());
        const std::optional<double> value = internal::ParseScaledDouble(parts[k], exponent10);
        if (!value) return error(StatusCode::kParseError, column, f, "not a number: '" + std::string(parts[k]) + "'");
        if (!std::isfinite(*value)) {
          return error(StatusCode::kInvalidArgument, column, f, "non-finite value '" + std::string(parts[k]) + "'");
        }
        out[k] = *value;
      }
      return util::Status::Ok();
    };
    BopResult r;
    int* const ids[3] = {&r.scene_id, &r.im_id, &r.obj_id};
    for (std::size_t f = 0; f < 3; ++f) {
      const std::vector<std::string_view> parts = internal::SplitWhitespace(fields[f]);
      const std::optional<std::int64_t> id = parts.size() == 1 ? internal::ParseInt(parts[0]) : std::nullopt;
      if (!id || *id < 0 || *id > std::numeric_limits<int>::max()) {
        return error(StatusCode::kParseError, columns[f], f,
                     "expected a non-negative integer, got '" + std::string(fields[f]) + "'");
      }
      *ids[f] = static_cast<int>(*id);
    }
    PV_RETURN_IF_ERROR(numbers(3, 1, 0, &r.score));
    double rotation[9];
    PV_RETURN_IF_ERROR(numbers(4, 9, 0, rotation));
    for (int k = 0; k < 9; ++k) r.cam_from_obj.rotation(k / 3, k % 3) = rotation[k];
    std::optional<int> decimal_places;
    double largest = -1;
    const std::vector<std::string_view> r_parts = internal::SplitWhitespace(fields[4]);
    for (std::size_t k = 0; k < r_parts.size(); ++k) {
      const WrittenPrecision precision = PrecisionOf(r_parts[k]);
      if (precision.significant_digits >= 2 && std::abs(rotation[k]) > largest) {
        largest = std::abs(rotation[k]);
        decimal_places = precision.decimal_places;
      }
    }
    if (const std::string problem = RotationProblem(r.cam_from_obj.rotation, decimal_places); !problem.empty()) {
      return error(StatusCode::kInvalidArgument, columns[4], 4, problem);
    }
    PV_RETURN_IF_ERROR(numbers(5, 3, -kMillimetreExponent, r.cam_from_obj.translation.data()));
    PV_RETURN_IF_ERROR(numbers(6, 1, 0, &r.time_s));
    const auto [it, inserted] = times.emplace(ImageKey{r.scene_id, r.im_id}, std::make_pair(r.time_s, line_number));
    if (!inserted && it->second.first != r.time_s) {
      return error(StatusCode::kInvalidArgument, columns[6], 6,
                   ImageName(it->first) + " has time " + FormatDouble(r.time_s) + " here but " +
                       FormatDouble(it->second.first) + " on line " + std::to_string(it->second.second) +
                       "; BOP requires one time per image");
    }
    results.push_back(r);
  }
  return results;
}

util::Result<std::string> BopResultsFileName(std::string_view method, std::string_view dataset, std::string_view split,
                                             std::string_view split_type) {
  if (method.empty() || dataset.empty() || split.empty()) {
    return util::InvalidArgument("method, dataset and split of a BOP result file name must not be empty");
  }
  if (method.find('_') != std::string_view::npos) {
    return util::InvalidArgument("BOP method names must not contain '_': '" + std::string(method) + "'");
  }
  std::string name = std::string(method) + "_" + std::string(dataset) + "-" + std::string(split);
  if (!split_type.empty()) name += "-" + std::string(split_type);
  return name + ".csv";
}

}  // namespace posevote::io
