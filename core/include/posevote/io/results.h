// BOP'19 result files (docs/references.md §7, bop_toolkit's inout.save_bop_results /
// load_bop_results): CSV with the header line
//   scene_id,im_id,obj_id,score,R,t,time
// and one estimate per line: R = 9 numbers separated by spaces (row-major), t = 3 numbers in
// millimetres separated by spaces, time = seconds for the whole image (−1 if unknown; every
// estimate of one image must carry the same time).
//
// Units: BopResult holds metres (translation) and seconds; millimetres exist only in the file.
// Numbers are written as the shortest text that reads back as the same double, and the m ↔ mm
// conversion moves the decimal point in the text instead of multiplying, so
// Read(Write(results)) reproduces every double bit for bit.
//
// Thread-safety: the functions keep no state.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "posevote/geometry/types.h"
#include "posevote/util/status.h"

namespace posevote::io {

// The exact header line of a BOP'19 result file.
inline constexpr std::string_view kBopResultsHeader = "scene_id,im_id,obj_id,score,R,t,time";

struct BopResult {
  int scene_id = 0;
  int im_id = 0;
  int obj_id = 0;
  double score = 0;
  geometry::Rigid3d cam_from_obj;  // R and t (metres); the file stores t in mm
  double time_s = -1;              // seconds for the image, −1 when unknown
};

// The results as CSV text (header line, then one line per result, '\n' line ends).
// Errors: kInvalidArgument for a non-finite number or for estimates of one image with
// different times.
util::Result<std::string> FormatBopResults(const std::vector<BopResult>& results);

// FormatBopResults written to `path`; kIoError when the file cannot be written.
util::Status WriteBopResults(const std::filesystem::path& path, const std::vector<BopResult>& results);

// Reads a result file. Blank lines are skipped and "\r\n" line ends accepted. Errors name the
// file, the line, the column and the field (`results.csv:7:12: field R: expected 9 numbers,
// got 8`): kNotFound, kIoError, kParseError (a header other than kBopResultsHeader, a line
// without 7 fields, a bad number), kInvalidArgument (a non-finite value, estimates of one image
// with different times, an R that is not a rotation: max |RᵀR − I| above 1e-6 plus what
// rounding R to the decimal places the line writes can cause, or det(R) < 0).
util::Result<std::vector<BopResult>> ReadBopResults(const std::filesystem::path& path);
// The same for the file's text (`file` names it in messages); ReadBopResults reads the bytes
// and calls this.
util::Result<std::vector<BopResult>> ParseBopResults(std::string_view text, const std::string& file);

// The file name BOP expects: METHOD_DATASET-SPLIT[-SPLITTYPE].csv, e.g.
// ("posevote", "ycbv", "test", "") → "posevote_ycbv-test.csv". Errors: kInvalidArgument when a
// part is empty (split_type may be) or the method contains '_' (BOP splits the name at it).
util::Result<std::string> BopResultsFileName(std::string_view method, std::string_view dataset, std::string_view split,
                                             std::string_view split_type = "");

}  // namespace posevote::io
