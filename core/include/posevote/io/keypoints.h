// Keypoint files of an object model (docs/references.md §3.3).
//
// posevote's own file is a small JSON object, one per model:
//   {"obj_id": 1, "units": "m", "center": [x, y, z], "keypoints": [[x, y, z], ...],
//    "method": "fps", "first": "center"}
// in the object frame. "method" says how the keypoints were chosen (e.g. "fps" for farthest
// point sampling over the model vertices, "orb_fps", "corners") and "first" how that selection
// was seeded (e.g. "center", or "vertex 812"): the reference FPS code seeds from a random vertex,
// so the file, not the method, is what makes keypoints reproducible. "units" is "m" when
// written; the reader also accepts "mm" and converts to metres.
//
// The reference repositories ship plain text instead: one "x y z" row per line
// (PVN3D farthest.txt / corners.txt; FFB6D and DFTr <cls>_8_kps.txt, <cls>_corners.txt, all in
// metres in the object frame; MP6D obj_XX_{8_kps,corners,fps}.txt). ReadKeypointsText reads
// those; the caller gives the units, as the files carry none.
//
// Mapping: KeypointSet.keypoints/center are pipeline::ObjectModel::keypoints/center.
// Thread-safety: the functions keep no state.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <string_view>

#include "posevote/geometry/types.h"
#include "posevote/util/status.h"

namespace posevote::io {

struct KeypointSet {
  int obj_id = 0;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // object frame, metres (the bbox center)
  Points3d keypoints;                                // K × 3, object frame, metres, without the center
  std::string method;                                // how they were chosen ("fps", ...)
  std::string first;                                 // how the selection was seeded
};

// Writes the JSON file (units "m"; numbers as the shortest text that reads back exactly).
// Errors: kInvalidArgument for a non-finite value; kIoError when the file cannot be written.
util::Status WriteKeypointsJson(const std::filesystem::path& path, const KeypointSet& keypoints);

// Reads the JSON file. "obj_id", "center" and "keypoints" are required (at least one keypoint);
// "units" defaults to "m"; "method" and "first" default to "". Errors name the file and the key
// (`keypoints[3]: expected 3 numbers, got 2`): kNotFound, kIoError, kParseError (bad JSON, a
// missing key, a wrong type or length), kInvalidArgument (unknown units, a non-finite value).
util::Result<KeypointSet> ReadKeypointsJson(const std::filesystem::path& path);
// The same for the file's text (`file` names it in messages); ReadKeypointsJson reads the bytes
// and calls this.
util::Result<KeypointSet> ParseKeypointsJson(std::string_view text, const std::string& file);

// Reads a reference keypoint text file: rows of three numbers separated by spaces, tabs or
// commas; blank lines and lines starting with '#' are skipped. Each value is multiplied by
// `scale_to_m` (1.0 for the FFB6D/PVN3D/DFTr files, which are in metres; 0.001 for millimetres).
// Errors name the file and the line (and the column of a bad value): kNotFound, kIoError,
// kParseError (a row without exactly 3 numbers, no rows at all), kInvalidArgument (a
// non-finite value, a scale that is not finite and > 0).
util::Result<Points3d> ReadKeypointsText(const std::filesystem::path& path, double scale_to_m);
// The same for the file's text (`file` names it in messages).
util::Result<Points3d> ParseKeypointsText(std::string_view text, const std::string& file, double scale_to_m);

}  // namespace posevote::io
