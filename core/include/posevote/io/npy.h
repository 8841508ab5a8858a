// Readers of the array files numpy writes: `.npy` (numpy.save) and `.npz` (numpy.savez and
// numpy.savez_compressed: a zip archive of NAME.npy members, stored or deflated), torch-free and
// without Python.
//
// The .npy layout (numpy's format.py, versions 1.0, 2.0 and 3.0): the magic "\x93NUMPY", the
// major and minor version bytes, the header length (2 bytes little-endian in 1.0, 4 in 2.0/3.0),
// then the header, a Python dict literal padded with spaces and ended by '\n':
//   {'descr': '<f4', 'fortran_order': False, 'shape': (500, 3), }
// then the elements, numel × the element size, in C order (or Fortran order when fortran_order).
// Element types read: little-endian float32 '<f4', float64 '<f8', int32 '<i4', int64 '<i8', uint8
// '|u1' and bool '|b1' (what numpy writes for them on a little-endian machine).
//
// It is a parser of untrusted bytes: every length, the shape's element count and the data size
// are checked. Errors name the file (and, in an .npz, the member) and say what was expected:
// kNotFound / kIoError (reading), kParseError (not an .npy or zip file, a malformed header,
// truncated or surplus data, a damaged archive), kFailedPrecondition (a valid file with something
// this reader does not read: a big-endian, structured, object or other element type),
// kInvalidArgument (a limit of NpyReadLimits exceeded; the message names the limit).
//
// Thread-safety: pure functions; the arrays are plain values.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "posevote/util/status.h"

namespace posevote::io {

enum class NpyDType { kFloat32, kFloat64, kInt32, kInt64, kUInt8, kBool };
std::string_view NpyDTypeName(NpyDType dtype);  // "float32", …, as numpy names them
int NpyDTypeSize(NpyDType dtype);               // bytes per element

// One array, its elements little-endian in C (row-major) order: a Fortran-order file is reordered
// on reading.
struct NpyArray {
  NpyDType dtype = NpyDType::kFloat32;
  std::vector<std::int64_t> shape;  // empty for a 0-d array (a scalar)
  std::vector<std::uint8_t> data;   // numel() × NpyDTypeSize(dtype) bytes
  std::int64_t numel() const;
  bool is_float() const { return dtype == NpyDType::kFloat32 || dtype == NpyDType::kFloat64; }
  // "(500, 3)", "(8,)", "()" as numpy prints shapes.
  std::string ShapeText() const;
  // Element i (C order) as a double (an int64 beyond 2^53 rounds) and as an integer (a float
  // array's element truncated; callers check is_float() first where that matters).
  double Real(std::int64_t i) const;
  std::int64_t Integer(std::int64_t i) const;
};

struct NpyReadLimits {
  std::uint64_t max_file_bytes = std::uint64_t{16} << 30;      // the file itself
  std::uint64_t max_inflated_bytes = std::uint64_t{16} << 30;  // an .npz's deflated members, inflated
};

// The .npy bytes [data, data + size); `what` names them in messages ("FILE" or "FILE: member
// 'points.npy'").
util::Result<NpyArray> ParseNpy(const std::uint8_t* data, std::size_t size, const std::string& what);
util::Result<NpyArray> ReadNpy(const std::filesystem::path& path, const NpyReadLimits& limits = {});

// An .npz: its arrays by member name without ".npy", in archive order (members not ending in
// ".npy" are not arrays and are left out).
struct NpzFile {
  std::string path;
  std::vector<std::pair<std::string, NpyArray>> arrays;
  // The array `name`, or nullptr.
  const NpyArray* Find(std::string_view name) const;
  // "points, labels, kp_offsets" (the names, for messages).
  std::string Names() const;
};

// The same on bytes in memory; `name` stands for the file in messages.
util::Result<NpzFile> ParseNpz(std::vector<std::uint8_t> bytes, const std::string& name, const NpyReadLimits& limits = {});
util::Result<NpzFile> ReadNpz(const std::filesystem::path& path, const NpyReadLimits& limits = {});

}  // namespace posevote::io
