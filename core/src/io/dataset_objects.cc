#include "posevote/io/dataset_objects.h"

#include <algorithm>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <system_error>

#include "json_file.h"
#include "posevote/geometry/keypoints.h"
#include "posevote/geometry/mesh.h"
#include "posevote/io/bop_writer.h"
#include "posevote/io/dataset_record.h"
#include "posevote/io/keypoints.h"
#include "posevote/util/files.h"
#include "text_file.h"

namespace posevote::io {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr const char* kObjectsFormat = "posevote_objects";
constexpr int kObjectsVersion = 1;

bool IsFolder(const fs::path& path) {
  std::error_code ec;
  return fs::is_directory(path, ec);
}

}  // namespace

int ObjIdFromModelFileName(const fs::path& model) {
  const std::string stem = model.stem().string();
  if (model.extension() != ".ply" || stem.rfind("obj_", 0) != 0 || stem.size() == 4 || stem.size() > 13) return -1;
  if (stem.find_first_not_of("0123456789", 4) != std::string::npos) return -1;
  return std::stoi(stem.substr(4));
}

util::Result<cv::Mat> ReadModelTexture(const fs::path& ply, const MeshData& mesh) {
  if (mesh.texcoords.rows() == 0 || mesh.texture_file.empty()) return cv::Mat();
  const fs::path file = ply.parent_path() / mesh.texture_file;
  const cv::Mat bgr = cv::imread(file.string(), cv::IMREAD_COLOR);
  if (bgr.empty()) return util::NotFound(ply.string() + ": texture '" + mesh.texture_file + "' not found or unreadable");
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

util::Status WriteDatasetObjectFiles(const fs::path& root, int obj_id, const MeshData& mesh_m, const cv::Mat& texture_rgb,
                                     int num_keypoints, bool eval_models) {
  KeypointSet keypoints;
  keypoints.obj_id = obj_id;
  keypoints.center = geometry::BoundingBoxCenter(mesh_m.vertices);
  util::Result<Points3d> selected = geometry::SelectKeypoints(mesh_m.vertices, num_keypoints);
  if (!selected.ok()) return selected.status();
  keypoints.keypoints = *selected;
  keypoints.method = "fps";
  keypoints.first = "center";
  PV_RETURN_IF_ERROR(WriteBopModel(root / "models", obj_id, mesh_m, texture_rgb));
  PV_RETURN_IF_ERROR(WriteKeypointsJson(root / "models" / ("obj_" + BopId(obj_id) + "_keypoints.json"), keypoints));
  if (eval_models) PV_RETURN_IF_ERROR(WriteBopModel(root / "models_eval", obj_id, EvalModelMesh(mesh_m)));
  return util::Status::Ok();
}

MeshData EvalModelMesh(const MeshData& mesh_m) {
  const geometry::TriangleMesh welded = geometry::WeldVertices({mesh_m.vertices, mesh_m.faces});
  const double max_edge_m = kEvalModelMaxEdgeFraction * geometry::Diameter(welded.vertices);
  const geometry::TriangleMesh resampled = max_edge_m > 0 ? geometry::SplitLongEdges(welded, max_edge_m) : welded;
  MeshData eval_mesh;
  eval_mesh.vertices = resampled.vertices;
  eval_mesh.faces = resampled.faces;
  eval_mesh.normals = geometry::VertexNormals(resampled);
  eval_mesh.num_source_faces = static_cast<int>(resampled.faces.rows());
  return eval_mesh;
}

util::Status WriteDatasetObjectInfos(const fs::path& root, const std::map<int, BopModelInfo>& infos, bool eval_models) {
  PV_RETURN_IF_ERROR(WriteBopModelsInfo(root / "models" / "models_info.json", infos));
  if (eval_models) PV_RETURN_IF_ERROR(WriteBopModelsInfo(root / "models_eval" / "models_info.json", infos));
  return util::Status::Ok();
}

util::Status WriteDatasetObjects(const fs::path& root, const std::vector<DatasetObject>& objects) {
  std::vector<DatasetObject> sorted = objects;
  std::sort(sorted.begin(), sorted.end(), [](const DatasetObject& a, const DatasetObject& b) { return a.obj_id < b.obj_id; });
  json list = json::array();
  for (const DatasetObject& o : sorted) {
    json entry = {{"obj_id", o.obj_id}, {"name", o.name}, {"source", o.source}};
    if (o.source != "built-in") {
      entry["scale"] = o.scale;
      entry["centred"] = o.centred;
    }
    list.push_back(entry);
  }
  const json j = {{"format", kObjectsFormat}, {"version", kObjectsVersion}, {"objects", list}};
  return internal::WriteFileBytes(root / kDatasetObjectsFile, j.dump(2) + "\n");
}

util::Result<std::vector<DatasetObject>> ReadDatasetObjects(const fs::path& root) {
  const fs::path path = root / kDatasetObjectsFile;
  std::error_code ec;
  if (!fs::exists(path, ec)) return std::vector<DatasetObject>();
  internal::Checked<json> parsed = internal::LoadJsonFile(path);
  if (!parsed.ok()) return parsed.status();
  std::vector<internal::FileProblem> problems;
  const internal::JsonChecker check(path.string(), problems);
  const internal::KeyPath top;
  const json& j = *parsed;
  const auto first = [&]() -> util::Status { return problems.front().ToStatus(); };
  if (!check.IsObject(j, top)) return first();
  const json* format = check.Member(j, top, "format", true);
  if (format == nullptr) return first();
  if (*format != kObjectsFormat) {
    check.Fail(top.Member("format"), "expected \"" + std::string(kObjectsFormat) + "\", got " + format->dump());
    return first();
  }
  int version = 0;
  if (!check.IntMember(j, top, "version", version)) return first();
  if (version != kObjectsVersion) {
    check.Fail(top.Member("version"), "version " + std::to_string(version) + " is not known to this posevote");
    return first();
  }
  const json* list = check.Member(j, top, "objects", true);
  const internal::KeyPath list_key = top.Member("objects");
  if (list == nullptr || !check.IsArray(*list, list_key)) return first();
  std::vector<DatasetObject> objects;
  for (std::size_t i = 0; i < list->size(); ++i) {
    const internal::KeyPath key = list_key.Index(i);
    const json& entry = (*list)[i];
    DatasetObject o;
    if (!check.IsObject(entry, key) || !check.IntMember(entry, key, "obj_id", o.obj_id)) return first();
    for (const auto& [name, out] : {std::pair{"name", &o.name}, std::pair{"source", &o.source}}) {
      const json* value = check.Member(entry, key, name, true);
      if (value == nullptr) return first();
      if (!value->is_string()) {
        check.Fail(key.Member(name), "expected a string, got " + internal::DescribeJson(*value));
        return first();
      }
      *out = value->get<std::string>();
    }
    if (entry.contains("scale") && !check.NumberMember(entry, key, "scale", o.scale)) return first();
    if (entry.contains("centred")) {
      if (!entry["centred"].is_boolean()) {
        check.Fail(key.Member("centred"), "expected true or false, got " + internal::DescribeJson(entry["centred"]));
        return first();
      }
      o.centred = entry["centred"].get<bool>();
    }
    objects.push_back(std::move(o));
  }
  return objects;
}

util::Result<AddObjectSummary> AddObjectToDataset(const fs::path& root, const CheckedModel& model,
                                                  const cv::Mat& texture_rgb, const AddObjectOptions& options) {
  PV_RETURN_IF_ERROR(model.report.status());
  if (!IsFolder(root)) return util::NotFound(root.string() + ": dataset folder not found");
  if (options.num_keypoints < 1) {
    return util::InvalidArgument("--keypoints must be at least 1, got " + std::to_string(options.num_keypoints));
  }
  AddObjectSummary summary;
  summary.info = ModelInfoFromReport(0, model.report);
  PV_RETURN_IF_ERROR(ParseSymmetrySpecs(options.symmetries, summary.info));

  util::Result<util::FileLock> lock = util::FileLock::Acquire(root / kDatasetLockFile);
  if (!lock.ok()) {
    if (lock.status().code() != util::StatusCode::kFailedPrecondition) return lock.status();
    return util::FailedPrecondition(root.string() + ": another writer is writing this dataset (" +
                                    lock.status().message() + "); wait for it to finish");
  }
  PV_RETURN_IF_ERROR(CheckDatasetComplete(root));

  const fs::path info_path = root / "models" / "models_info.json";
  std::map<int, BopModelInfo> infos;
  std::error_code ec;
  const bool had_models = fs::exists(info_path, ec);
  if (had_models) {
    util::Result<std::map<int, BopModelInfo>> read = ReadBopModelsInfo(info_path);
    if (!read.ok()) return read.status();
    infos = std::move(read).value();
  }
  // models_eval/ mirrors models/: written when the dataset has one, or when this is its first object.
  summary.eval_models = !had_models || IsFolder(root / "models_eval");

  int obj_id = options.obj_id >= 0 ? options.obj_id : ObjIdFromModelFileName(model.report.file);
  if (obj_id < 0) obj_id = infos.empty() ? 1 : infos.rbegin()->first + 1;
  if (obj_id < 1 || obj_id > 999999) {
    return util::InvalidArgument("--obj-id must be 1 to 999999 (a BOP object id), got " + std::to_string(obj_id));
  }
  summary.obj_id = obj_id;
  summary.replaced = infos.count(obj_id) > 0;
  if (summary.replaced && !options.replace) {
    return util::Status(util::StatusCode::kAlreadyExists,
                        info_path.string() + ": object " + std::to_string(obj_id) +
                            " is already in the dataset; pass --replace to replace it, or --obj-id N for another id");
  }
  summary.info.obj_id = obj_id;
  summary.info.posevote_source = fs::absolute(model.report.file, ec).lexically_normal().string();

  PV_RETURN_IF_ERROR(
      WriteDatasetObjectFiles(root, obj_id, model.mesh, texture_rgb, options.num_keypoints, summary.eval_models));
  infos[obj_id] = summary.info;
  PV_RETURN_IF_ERROR(WriteDatasetObjectInfos(root, infos, summary.eval_models));

  util::Result<std::vector<DatasetObject>> objects = ReadDatasetObjects(root);
  if (!objects.ok()) return objects.status();
  std::vector<DatasetObject> list;
  for (DatasetObject& o : *objects) {
    if (o.obj_id != obj_id) list.push_back(std::move(o));
  }
  DatasetObject added;
  added.obj_id = obj_id;
  added.name = options.name.empty() ? fs::path(model.report.file).stem().string() : options.name;
  added.source = summary.info.posevote_source;
  added.scale = model.report.scale;
  added.centred = model.report.centred;
  list.push_back(added);
  PV_RETURN_IF_ERROR(WriteDatasetObjects(root, list));
  return summary;
}

}  // namespace posevote::io
