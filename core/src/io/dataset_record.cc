#include "posevote/io/dataset_record.h"

#include <nlohmann/json.hpp>
#include <system_error>
#include <vector>

#include "json_file.h"
#include "text_file.h"

namespace posevote::io {
namespace fs = std::filesystem;
using internal::FileProblem;
using internal::JsonChecker;
using internal::KeyPath;
using json = nlohmann::json;

namespace {

constexpr const char* kFormat = "posevote_dataset";
constexpr int kVersion = 1;

}  // namespace

util::Status WriteDatasetRecord(const fs::path& root, const DatasetRecord& record) {
  json arguments = json::object();
  for (const auto& [name, value] : record.arguments) arguments[name] = value;
  const json j = {{"format", kFormat},
                  {"version", kVersion},
                  {"generator", record.generator},
                  {"posevote_version", record.posevote_version},
                  {"arguments", arguments},
                  {"scenes_total", record.scenes_total},
                  {"scenes_done", record.scenes_done},
                  {"complete", record.complete}};
  return internal::WriteFileBytes(root / kDatasetRecordFile, j.dump(2) + "\n");
}

util::Result<std::optional<DatasetRecord>> ReadDatasetRecord(const fs::path& root) {
  const fs::path path = root / kDatasetRecordFile;
  std::error_code ec;
  if (!fs::exists(path, ec)) return std::optional<DatasetRecord>();
  internal::Checked<json> parsed = internal::LoadJsonFile(path);
  if (!parsed.ok()) return parsed.status();
  std::vector<FileProblem> problems;
  const JsonChecker check(path.string(), problems);
  const KeyPath top;
  const json& j = *parsed;
  const auto first = [&]() -> util::Status { return problems.front().ToStatus(); };
  if (!check.IsObject(j, top)) return first();
  const auto text = [&](std::string_view name, std::string& out) {
    const json* value = check.Member(j, top, name, true);
    if (value == nullptr) return false;
    if (!value->is_string()) {
      check.Fail(top.Member(name), "expected a string, got " + internal::DescribeJson(*value));
      return false;
    }
    out = value->get<std::string>();
    return true;
  };
  std::string format;
  int version = 0;
  if (!text("format", format)) return first();
  if (format != kFormat) {
    check.Fail(top.Member("format"), "expected \"" + std::string(kFormat) + "\", got \"" + format + "\"");
    return first();
  }
  if (!check.IntMember(j, top, "version", version)) return first();
  if (version != kVersion) {
    check.Fail(top.Member("version"), "version " + std::to_string(version) + " is not known to this posevote (reads " +
                                          std::to_string(kVersion) + ")");
    return first();
  }
  DatasetRecord record;
  if (!text("generator", record.generator) || !text("posevote_version", record.posevote_version)) return first();
  const json* arguments = check.Member(j, top, "arguments", true);
  if (arguments == nullptr || !check.IsObject(*arguments, top.Member("arguments"))) return first();
  const KeyPath arguments_key = top.Member("arguments");
  for (const auto& [name, value] : arguments->items()) {
    if (!value.is_string()) {
      check.Fail(arguments_key.Member(name), "expected a string, got " + internal::DescribeJson(value));
      return first();
    }
    record.arguments[name] = value.get<std::string>();
  }
  if (!check.IntMember(j, top, "scenes_total", record.scenes_total) ||
      !check.IntMember(j, top, "scenes_done", record.scenes_done)) {
    return first();
  }
  if (record.scenes_done < 0 || record.scenes_done > record.scenes_total) {
    check.Fail(top.Member("scenes_done"), "expected 0 to scenes_total (" + std::to_string(record.scenes_total) +
                                              "), got " + std::to_string(record.scenes_done));
    return first();
  }
  const json* complete = check.Member(j, top, "complete", true);
  if (complete == nullptr) return first();
  if (!complete->is_boolean()) {
    check.Fail(top.Member("complete"), "expected true or false, got " + internal::DescribeJson(*complete));
    return first();
  }
  record.complete = complete->get<bool>();
  return std::optional<DatasetRecord>(std::move(record));
}

util::Status CheckDatasetComplete(const fs::path& root) {
  util::Result<std::optional<DatasetRecord>> record = ReadDatasetRecord(root);
  if (!record.ok()) return record.status();
  if (!record->has_value() || (*record)->complete) return util::Status::Ok();
  const DatasetRecord& r = **record;
  return util::FailedPrecondition((root / kDatasetRecordFile).string() + ": the dataset is incomplete: " + r.generator +
                                  " wrote " + std::to_string(r.scenes_done) + " of " + std::to_string(r.scenes_total) +
                                  " scenes and did not finish (interrupted, or a write failed); run the same " +
                                  r.generator + " command again with --resume, or with --overwrite");
}

}  // namespace posevote::io
