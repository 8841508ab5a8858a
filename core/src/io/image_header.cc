#include "image_header.h"

#include <array>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <system_error>

namespace posevote::io::internal {

namespace fs = std::filesystem;
using util::StatusCode;

namespace {

FileProblem HeaderProblem(StatusCode code, const fs::path& path, const std::string& message) {
  return FileProblem::At(code, path.string(), 0, 0, "", message);
}

// Sequential reads of a binary file; a short read is remembered, not thrown.
class ByteReader {
 public:
  explicit ByteReader(const fs::path& path) : in_(path, std::ios::binary) {}
  bool is_open() const { return in_.is_open(); }
  bool Read(void* out, std::size_t size) {
    in_.read(static_cast<char*>(out), static_cast<std::streamsize>(size));
    return static_cast<std::size_t>(in_.gcount()) == size;
  }
  bool Seek(std::uint64_t offset) {
    in_.clear();
    in_.seekg(static_cast<std::streamoff>(offset));
    return static_cast<bool>(in_);
  }
  bool Skip(std::uint64_t size) {
    in_.seekg(static_cast<std::streamoff>(size), std::ios::cur);
    return static_cast<bool>(in_);
  }
  // Big-endian (`big`) or little-endian unsigned integer of `size` bytes (2 or 4).
  std::optional<std::uint32_t> Uint(std::size_t size, bool big) {
    std::array<unsigned char, 4> b{};
    if (!Read(b.data(), size)) return std::nullopt;
    std::uint32_t value = 0;
    for (std::size_t i = 0; i < size; ++i) {
      const std::size_t shift = 8 * (big ? size - 1 - i : i);
      value |= static_cast<std::uint32_t>(b[i]) << shift;
    }
    return value;
  }

 private:
  std::ifstream in_;
};

Checked<ImageHeader> Sized(const fs::path& path, const char* format, std::uint64_t width, std::uint64_t height) {
  constexpr std::uint64_t kMax = std::numeric_limits<int>::max();
  if (width == 0 || height == 0 || width > kMax || height > kMax) {
    return HeaderProblem(
        StatusCode::kParseError, path,
        std::string(format) + " header gives an invalid size " + std::to_string(width) + "×" + std::to_string(height));
  }
  return ImageHeader{static_cast<int>(width), static_cast<int>(height), format};
}

Checked<ImageHeader> PngHeader(ByteReader& in, const fs::path& path) {
  // After the 8-byte signature: the IHDR chunk, length 13, width and height big-endian.
  const std::optional<std::uint32_t> length = in.Uint(4, true);
  std::array<char, 4> type{};
  const bool has_type = length && in.Read(type.data(), type.size());
  const std::optional<std::uint32_t> width = has_type ? in.Uint(4, true) : std::nullopt;
  const std::optional<std::uint32_t> height = width ? in.Uint(4, true) : std::nullopt;
  if (!height) return HeaderProblem(StatusCode::kParseError, path, "PNG file cut short in its IHDR header");
  if (*length != 13 || std::memcmp(type.data(), "IHDR", 4) != 0) {
    return HeaderProblem(StatusCode::kParseError, path, "PNG file does not start with an IHDR chunk");
  }
  return Sized(path, "PNG", *width, *height);
}

bool IsJpegFrameMarker(unsigned marker) {
  // SOF0–SOF15 except DHT (C4), JPG (C8) and DAC (CC).
  return marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
}

Checked<ImageHeader> JpegHeader(ByteReader& in, const fs::path& path) {
  const auto cut = [&] {
    return HeaderProblem(StatusCode::kParseError, path, "JPEG file cut short before its frame header");
  };
  for (;;) {
    unsigned char byte = 0;
    if (!in.Read(&byte, 1)) return cut();
    if (byte != 0xFF) {
      return HeaderProblem(StatusCode::kParseError, path,
                           "JPEG file has data outside a segment before its frame header");
    }
    unsigned char marker = 0xFF;
    while (marker == 0xFF) {  // fill bytes
      if (!in.Read(&marker, 1)) return cut();
    }
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD8)) continue;  // no length field
    if (marker == 0xDA || marker == 0xD9) {
      return HeaderProblem(StatusCode::kParseError, path, "JPEG file has no frame header before its image data");
    }
    const std::optional<std::uint32_t> length = in.Uint(2, true);
    if (!length) return cut();
    if (*length < 2) return HeaderProblem(StatusCode::kParseError, path, "JPEG segment with a length below 2");
    if (IsJpegFrameMarker(marker)) {
      unsigned char precision = 0;
      if (*length < 8 || !in.Read(&precision, 1)) return cut();
      const std::optional<std::uint32_t> height = in.Uint(2, true);
      const std::optional<std::uint32_t> width = height ? in.Uint(2, true) : std::nullopt;
      if (!width) return cut();
      if (*height == 0) {
        return HeaderProblem(StatusCode::kParseError, path,
                             "JPEG frame header gives height 0 (defined later by a DNL marker; not supported)");
      }
      return Sized(path, "JPEG", *width, *height);
    }
    if (!in.Skip(*length - 2)) return cut();
  }
}

Checked<ImageHeader> TiffHeader(ByteReader& in, const fs::path& path, bool big) {
  const auto cut = [&] { return HeaderProblem(StatusCode::kParseError, path, "TIFF file cut short in its first IFD"); };
  const std::optional<std::uint32_t> ifd = in.Uint(4, big);
  if (!ifd || !in.Seek(*ifd)) return cut();
  const std::optional<std::uint32_t> count = in.Uint(2, big);
  if (!count) return cut();
  std::optional<std::uint32_t> width;
  std::optional<std::uint32_t> height;
  for (std::uint32_t i = 0; i < *count && !(width && height); ++i) {
    const std::optional<std::uint32_t> tag = in.Uint(2, big);
    const std::optional<std::uint32_t> type = tag ? in.Uint(2, big) : std::nullopt;
    const std::optional<std::uint32_t> n = type ? in.Uint(4, big) : std::nullopt;
    if (!n) return cut();
    // A SHORT value sits in the first two bytes of the 4-byte value field, a LONG fills it.
    std::optional<std::uint32_t> value;
    if (*type == 3) {
      value = in.Uint(2, big);
      if (value && !in.Skip(2)) value.reset();
    } else {
      value = in.Uint(4, big);
    }
    if (!value) return cut();
    if ((*tag == 256 || *tag == 257) && (*n != 1 || (*type != 3 && *type != 4))) {
      return HeaderProblem(StatusCode::kParseError, path, "TIFF image size is not one SHORT or LONG value");
    }
    if (*tag == 256) width = value;
    if (*tag == 257) height = value;
  }
  if (!width || !height) {
    return HeaderProblem(StatusCode::kParseError, path, "TIFF first IFD has no ImageWidth and ImageLength");
  }
  return Sized(path, "TIFF", *width, *height);
}

}  // namespace

Checked<ImageHeader> ReadImageHeader(const fs::path& path) {
  std::error_code error;
  if (!fs::exists(path, error)) return HeaderProblem(StatusCode::kNotFound, path, "image not found");
  errno = 0;
  ByteReader in(path);
  if (!in.is_open()) {
    return HeaderProblem(StatusCode::kIoError, path,
                         "cannot open the image: " + std::error_code(errno, std::generic_category()).message());
  }
  std::array<unsigned char, 8> signature{};
  if (!in.Read(signature.data(), 2)) {
    return HeaderProblem(StatusCode::kParseError, path, "not an image (the file is shorter than any image header)");
  }
  if (signature[0] == 0xFF && signature[1] == 0xD8) return JpegHeader(in, path);
  if (!in.Read(signature.data() + 2, 2)) {
    return HeaderProblem(StatusCode::kParseError, path, "not an image (the file is shorter than any image header)");
  }
  if (std::memcmp(signature.data(), "II*\0", 4) == 0) return TiffHeader(in, path, false);
  if (std::memcmp(signature.data(), "MM\0*", 4) == 0) return TiffHeader(in, path, true);
  if (std::memcmp(signature.data(), "II+\0", 4) == 0 || std::memcmp(signature.data(), "MM\0+", 4) == 0) {
    return HeaderProblem(StatusCode::kParseError, path, "BigTIFF images are not supported");
  }
  constexpr unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (in.Read(signature.data() + 4, 4) && std::memcmp(signature.data(), kPng, 8) == 0) return PngHeader(in, path);
  return HeaderProblem(StatusCode::kParseError, path, "not a PNG, JPEG or TIFF image");
}

}  // namespace posevote::io::internal
