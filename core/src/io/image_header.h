// Private to the io module: the width and height of a PNG, JPEG or TIFF file read from its
// header alone, so that a size can be checked before cv::imread allocates and decodes the whole
// image (a 2 MB PNG can claim 32768×32768 pixels: 3 GB decoded).
#pragma once

#include <filesystem>
#include <string>

#include "text_file.h"

namespace posevote::io::internal {

struct ImageHeader {
  int width = 0;
  int height = 0;
  const char* format = "";  // "PNG", "JPEG", "TIFF"
};

// Reads at most the bytes up to the size fields: PNG's IHDR chunk, JPEG's first SOFn segment
// (APPn and other segments before it are skipped by their lengths), TIFF's first IFD
// (ImageWidth and ImageLength, either byte order). Problems (naming the file): kNotFound (no
// file), kIoError (cannot be read), kParseError (empty, not one of the three formats by its
// signature, BigTIFF, a header cut short, a JPEG without a frame header before its scan, a zero
// or larger than 2^31 − 1 width or height).
Checked<ImageHeader> ReadImageHeader(const std::filesystem::path& path);

}  // namespace posevote::io::internal
