// ROOT/posevote_dataset.json: the record a posevote writer (`posevote synth`) keeps of the
// dataset it is writing, so that a reader can tell a finished dataset from one that was
// interrupted, and `synth --resume` can check that it continues the same run.
//
//   {"format": "posevote_dataset", "version": 1, "generator": "posevote synth",
//    "posevote_version": "0.1.0", "arguments": {"frames": "2", "seed": "11", ...},
//    "scenes_total": 3, "scenes_done": 1, "complete": false}
//
// The writer writes it with complete false before the first data file and after each finished
// scene, and with complete true after the last file (each write atomic). Arguments are text
// (numbers as their shortest exact decimal), compared exactly. A BOP dataset without the file
// (any other tool's) is not affected: the record is optional.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>

#include "posevote/util/status.h"

namespace posevote::io {

inline constexpr const char* kDatasetRecordFile = "posevote_dataset.json";
// The writers' lock (util::FileLock) of a dataset folder: `posevote synth` holds it for its whole
// run, `posevote dataset add-object` while it writes. It stays after the run.
inline constexpr const char* kDatasetLockFile = ".posevote_synth.lock";

struct DatasetRecord {
  std::string generator;         // "posevote synth"
  std::string posevote_version;  // of the writer
  std::map<std::string, std::string> arguments;
  int scenes_total = 0;
  int scenes_done = 0;
  bool complete = false;
};

// Writes ROOT/posevote_dataset.json atomically. Errors: kIoError naming the file.
util::Status WriteDatasetRecord(const std::filesystem::path& root, const DatasetRecord& record);

// The record of ROOT, or nullopt when ROOT has none. Errors: kParseError naming the file and the
// field for a file that is not such a record (a missing or mistyped field, another format or a
// newer version), kIoError when it cannot be read.
util::Result<std::optional<DatasetRecord>> ReadDatasetRecord(const std::filesystem::path& root);

// OK for a folder without a record or with a complete one; kFailedPrecondition naming the record
// when it says the dataset is incomplete ("... posevote synth wrote 1 of 3 scenes and did not
// finish ..."), or ReadDatasetRecord's error. BopDataset::Open calls it.
util::Status CheckDatasetComplete(const std::filesystem::path& root);

}  // namespace posevote::io
