// BOP images: finding a frame's colour and depth files, reading them within the camera's size
// (the header is checked before any pixel is decoded), and depth PNGs to metres (io/bop.h).
#include "posevote/io/bop.h"

#include <cstdint>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "bop_internal.h"
#include "image_header.h"
#include "posevote/util/check.h"

namespace posevote::io {

using internal::ImageHeader;
using bop_internal::DescribeType;
using bop_internal::Exists;
using bop_internal::FindImage;
using bop_internal::ImageProblem;
using bop_internal::MissingImage;
using bop_internal::Names;
using bop_internal::ReadImageWithinCamera;

namespace {

// No image of a frame may hold more pixels than this, whatever the camera says (an 8192×8192
// 16-bit image is 128 MiB decoded); checked on the header, before decoding.
constexpr std::int64_t kMaxImagePixels = std::int64_t{1} << 26;

// Decodes a whole image; callers check its header first (Impl::Load).
Checked<cv::Mat> ReadImage(const fs::path& path, int flags) {
  cv::Mat image;
  try {
    image = cv::imread(path.string(), flags);
  } catch (const cv::Exception& error) {
    return ImageProblem(StatusCode::kParseError, path, std::string("cannot decode the image: ") + error.what());
  }
  if (image.empty()) return ImageProblem(StatusCode::kParseError, path, "cannot decode the image");
  return image;
}

}  // namespace

namespace bop_internal {

// The first existing SCENE/DIR/STEM.EXT over dirs × exts, or the first candidate (for messages).
std::pair<fs::path, bool> FindImage(const fs::path& scene_path, Names dirs, const std::string& stem, Names exts) {
  for (const char* dir : dirs) {
    for (const char* ext : exts) {
      fs::path path = scene_path / dir / (stem + ext);
      if (Exists(path)) return {path, true};
    }
  }
  return {scene_path / dirs.front() / (stem + exts.front()), false};
}

FileProblem ImageProblem(StatusCode code, const fs::path& path, std::string message) {
  return FileProblem::At(code, path.string(), 0, 0, "", std::move(message));
}

FileProblem MissingImage(const fs::path& path, const std::string& also) {
  return ImageProblem(StatusCode::kNotFound, path,
                      "image not found" + (also.empty() ? "" : " (also looked for " + also + ")"));
}

// The header read and checked (no wider or taller than the camera, no more than kMaxImagePixels),
// then the image decoded and its size checked against the header.
// With `expected` (another image of the same frame, named by expected_source), the header must
// give exactly that size, also checked before decoding.
Checked<cv::Mat> ReadImageWithinCamera(const fs::path& path, int flags, int camera_width, int camera_height,
                                       const std::string& camera_source,
                                       const std::optional<cv::Size>& expected,
                                       const std::string& expected_source) {
  Checked<ImageHeader> header = internal::ReadImageHeader(path);
  if (!header.ok()) return header.problem();
  const std::string claimed = std::to_string(header->width) + "×" + std::to_string(header->height);
  if (header->width > camera_width || header->height > camera_height) {
    return ImageProblem(StatusCode::kInvalidArgument, path,
                        std::string(header->format) + " header gives " + claimed + " pixels, larger than the camera's " +
                            std::to_string(camera_width) + "×" + std::to_string(camera_height) + " (" +
                            camera_source + "); not decoded");
  }
  if (static_cast<std::int64_t>(header->width) * header->height > kMaxImagePixels) {
    return ImageProblem(StatusCode::kInvalidArgument, path,
                        std::string(header->format) + " header gives " + claimed + " pixels, more than the limit of " +
                            std::to_string(kMaxImagePixels) + "; not decoded");
  }
  if (expected && cv::Size(header->width, header->height) != *expected) {
    return ImageProblem(StatusCode::kInvalidArgument, path,
                        "image is " + claimed + ", but " + expected_source + " is " +
                            std::to_string(expected->width) + "×" + std::to_string(expected->height));
  }
  Checked<cv::Mat> image = ReadImage(path, flags);
  if (!image.ok()) return image;
  if (image->cols != header->width || image->rows != header->height) {
    return ImageProblem(StatusCode::kParseError, path,
                        "decoded image is " + std::to_string(image->cols) + "×" + std::to_string(image->rows) +
                            ", but its " + header->format + " header says " + claimed);
  }
  return image;
}

std::string DescribeType(const cv::Mat& image) {
  static constexpr const char* kDepths[] = {"8U", "8S", "16U", "16S", "32S", "32F", "64F", "16F"};
  return std::to_string(image.cols) + "×" + std::to_string(image.rows) + " " + kDepths[image.depth()] + "C" +
         std::to_string(image.channels());
}

}  // namespace bop_internal

util::Result<cv::Mat> ReadCameraImage(const std::filesystem::path& path, int imread_flags, int camera_width,
                                      int camera_height, const std::string& camera_source) {
  Checked<cv::Mat> image = ReadImageWithinCamera(path, imread_flags, camera_width, camera_height, camera_source);
  if (!image.ok()) return image.status();
  return std::move(image.value());
}

cv::Mat DepthToMetres(const cv::Mat& depth_png, double depth_scale_mm) {
  PV_CHECK(depth_png.type() == CV_16UC1);
  // depth [m] = png value · depth_scale [mm per unit] / 1000.
  const double metres_per_unit = depth_scale_mm / 1000.0;
  cv::Mat depth(depth_png.size(), CV_32FC1);
  for (int r = 0; r < depth_png.rows; ++r) {
    const std::uint16_t* in = depth_png.ptr<std::uint16_t>(r);
    float* out = depth.ptr<float>(r);
    for (int c = 0; c < depth_png.cols; ++c) out[c] = static_cast<float>(in[c] * metres_per_unit);
  }
  return depth;
}

}  // namespace posevote::io
