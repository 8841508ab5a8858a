// The fuzz entry points (see entries.h).
#include "entries.h"

#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/io/bop.h"
#include "posevote/io/keypoints.h"
#include "posevote/io/npy.h"
#include "posevote/io/ply.h"
#include "posevote/io/results.h"
#include "posevote/io/torch_file.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/plugin/loader.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/check.h"
#include "posevote/util/strings.h"

namespace posevote::fuzz {

namespace {

namespace fs = std::filesystem;

// `data` cut at every kPartSeparator; always at least one part.
std::vector<std::string_view> SplitParts(std::string_view data) {
  std::vector<std::string_view> parts;
  for (std::size_t begin = 0;;) {
    const std::size_t end = data.find(kPartSeparator, begin);
    parts.push_back(data.substr(begin, end == std::string_view::npos ? std::string_view::npos : end - begin));
    if (end == std::string_view::npos) return parts;
    begin = end + kPartSeparator.size();
  }
}

// The non-empty lines of `text`.
std::vector<std::string> Lines(std::string_view text) {
  std::vector<std::string> lines;
  for (std::string& line : util::Split(text, '\n')) {
    if (!line.empty()) lines.push_back(std::move(line));
  }
  return lines;
}

util::Status Failed(const util::Diagnostics& diagnostics) {
  PV_CHECK_MSG(diagnostics.has_errors(), "a parser failed without an error diagnostic");
  return util::ParseError(diagnostics.ToString());
}

bool Finite(const geometry::Rigid3d& pose) { return pose.rotation.allFinite() && pose.translation.allFinite(); }

// The plugins every config target run sees: the build tree's plugin libraries, loaded once
// (later loads of the same file into the same registry are no-ops), as `posevote check-config`
// does through the search path.
struct Plugins {
  plugin::Loader loader;
  plugin::Registry registry;
};
Plugins& SharedPlugins() {
  static Plugins* plugins = new Plugins();  // never destroyed: plugin objects outlive main
  return *plugins;
}

// --- config ------------------------------------------------------------------------------------

util::Status RunYaml(std::string_view data) {
  util::Diagnostics diagnostics;
  const std::optional<config::ConfigNode> root = config::ParseYamlString(data, "fuzz.yaml", diagnostics);
  if (!root) return Failed(diagnostics);
  (void)config::EmitYamlInline(*root);
  // EmitYaml promises text that reads back as the same tree: parse it and emit it again.
  const std::string emitted = config::EmitYaml(*root);
  util::Diagnostics again;
  const std::optional<config::ConfigNode> reread = config::ParseYamlString(emitted, "emitted.yaml", again);
  PV_CHECK_MSG(reread.has_value(), "EmitYaml wrote YAML that does not parse:\n" << emitted << again.ToString());
  PV_CHECK_MSG(config::EmitYaml(*reread) == emitted, "EmitYaml's output reads back as another tree:\n" << emitted);
  return util::Status::Ok();
}

// YAML config, then (after kPartSeparator) one --set override per line; what
// `posevote check-config FILE --set ...` does: parse, override, load plugins, resolve, compose.
util::Status RunConfig(std::string_view data) {
  const std::vector<std::string_view> parts = SplitParts(data);
  const std::vector<std::string> overrides = parts.size() > 1 ? Lines(parts[1]) : std::vector<std::string>{};
  util::Diagnostics diagnostics;
  std::optional<config::ConfigNode> root = config::ParseYamlString(parts[0], "fuzz.yaml", diagnostics);
  if (!root) return Failed(diagnostics);
  Plugins& plugins = SharedPlugins();
  const std::optional<pipeline::LoadedConfig> loaded =
      pipeline::LoadPipelineConfigTree(std::move(*root), "", overrides, plugins.loader, plugins.registry, diagnostics);
  if (!loaded) return Failed(diagnostics);
  // check-config's fit check from the manifests must not pass what composing refuses, nor
  // refuse what composing passes.
  util::Diagnostics declared;
  (void)pipeline::CheckStages(loaded->options, plugins.registry, declared);
  const std::unique_ptr<pipeline::Pipeline> composed =
      pipeline::Pipeline::Compose(loaded->options, plugins.registry, diagnostics);
  PV_CHECK_MSG(composed == nullptr || !declared.has_errors(),
               "CheckStages refused a pipeline that composes:\n" << declared.ToString());
  if (composed == nullptr) return Failed(diagnostics);
  // dump-config's output is a config too: it must load again.
  const std::string dumped = config::EmitYaml(loaded->resolved);
  util::Diagnostics again;
  std::optional<config::ConfigNode> reread = config::ParseYamlString(dumped, "dumped.yaml", again);
  PV_CHECK_MSG(reread.has_value(), "dump-config output does not parse:\n" << dumped << again.ToString());
  PV_CHECK_MSG(pipeline::LoadPipelineConfigTree(std::move(*reread), "", {}, plugins.loader, plugins.registry, again),
               "dump-config output does not load:\n"
                   << dumped << again.ToString());
  return util::Status::Ok();
}

// --- BOP ------------------------------------------------------------------------------------------

// The dataset-level context of the scene targets: the io tests' fixture (tests/io/bop_fixture.h):
// a 32×24 camera, objects 1..3, scene 1 with images 0 (objects 1 and 3), 1 (object 2) and 5.
const io::BopCamera& FixtureCamera() {
  static const io::BopCamera camera = [] {
    io::BopCamera c;
    c.intrinsics.fx = 100.5;
    c.intrinsics.fy = 101.25;
    c.intrinsics.cx = 15.5;
    c.intrinsics.cy = 11.75;
    c.intrinsics.width = 32;
    c.intrinsics.height = 24;
    c.depth_scale = 0.1;
    return c;
  }();
  return camera;
}
const std::map<int, io::BopModelInfo>& FixtureModels() {
  static const std::map<int, io::BopModelInfo> models = [] {
    std::map<int, io::BopModelInfo> m;
    for (int id = 1; id <= 3; ++id) m[id].obj_id = id;
    return m;
  }();
  return models;
}
constexpr std::string_view kFixtureSceneCamera =
    R"({"0": {"cam_K": [100.5, 0, 15.5, 0, 101.25, 11.75, 0, 0, 1], "depth_scale": 0.1},
        "1": {"cam_K": [101.5, 0, 15.625, 0, 101.75, 11.5, 0, 0, 1], "depth_scale": 0.1,
              "cam_R_w2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_w2c": [10, -20, 300]},
        "5": {"cam_K": [105.5, 0, 16.125, 0, 103.75, 10.5, 0, 0, 1], "depth_scale": 0.25}})";
constexpr std::string_view kFixtureSceneGt =
    R"({"0": [{"obj_id": 1, "cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [10, 20, 800]},
              {"obj_id": 3, "cam_R_m2c": [0, -1, 0, 1, 0, 0, 0, 0, 1], "cam_t_m2c": [-30, 5, 1200]}],
        "1": [{"obj_id": 2, "cam_R_m2c": [1, 0, 0, 0, 0, -1, 0, 1, 0], "cam_t_m2c": [0, 0, 500]}],
        "5": []})";

// Checks what a successful scene parse promises, and returns OK.
util::Status CheckScene(const util::Result<std::vector<io::BopImageInfo>>& images) {
  if (!images.ok()) return images.status();
  for (std::size_t i = 0; i < images->size(); ++i) {
    const io::BopImageInfo& info = (*images)[i];
    PV_CHECK(i == 0 || (*images)[i - 1].im_id < info.im_id);
    const geometry::CameraIntrinsics& k = info.camera;
    PV_CHECK_MSG(
        std::isfinite(k.fx) && std::isfinite(k.fy) && std::isfinite(k.cx) && std::isfinite(k.cy) && k.fx > 0 &&
            k.fy > 0,
        "image " << info.im_id << ": camera fx " << k.fx << " fy " << k.fy << " cx " << k.cx << " cy " << k.cy);
    PV_CHECK_MSG(std::isfinite(info.depth_scale) && info.depth_scale > 0, "depth_scale " << info.depth_scale);
    PV_CHECK(!info.cam_from_world || Finite(*info.cam_from_world));
    for (const io::BopGroundTruth& gt : info.ground_truth) {
      PV_CHECK_MSG(Finite(gt.cam_from_obj), "image " << info.im_id << ": non-finite ground-truth pose");
      PV_CHECK(!info.has_ground_truth || FixtureModels().count(gt.obj_id) == 1);
      PV_CHECK(!gt.info || std::isfinite(gt.info->visib_fract));
    }
  }
  return util::Status::Ok();
}

util::Status RunBopCamera(std::string_view data) {
  const util::Result<io::BopCamera> camera = io::ParseBopCamera(data, "camera.json");
  if (!camera.ok()) return camera.status();
  const geometry::CameraIntrinsics& k = camera->intrinsics;
  PV_CHECK_MSG(std::isfinite(k.fx) && std::isfinite(k.fy) && std::isfinite(k.cx) && std::isfinite(k.cy) && k.fx > 0 &&
                   k.fy > 0 && k.width > 0 && k.height > 0,
               "camera fx " << k.fx << " fy " << k.fy << " cx " << k.cx << " cy " << k.cy);
  PV_CHECK(!camera->depth_scale || (std::isfinite(*camera->depth_scale) && *camera->depth_scale > 0));
  return util::Status::Ok();
}

util::Status RunBopSceneCamera(std::string_view data) {
  return CheckScene(io::ParseBopScene({"fuzz/000001", std::string(data), std::nullopt, std::nullopt}, 1,
                                      FixtureCamera(), FixtureModels()));
}

util::Status RunBopSceneGt(std::string_view data) {
  return CheckScene(
      io::ParseBopScene({"fuzz/000001", std::string(kFixtureSceneCamera), std::string(data), std::nullopt}, 1,
                        FixtureCamera(), FixtureModels()));
}

util::Status RunBopSceneGtInfo(std::string_view data) {
  return CheckScene(io::ParseBopScene(
      {"fuzz/000001", std::string(kFixtureSceneCamera), std::string(kFixtureSceneGt), std::string(data)}, 1,
      FixtureCamera(), FixtureModels()));
}

util::Status RunBopModelsInfo(std::string_view data) {
  const util::Result<std::map<int, io::BopModelInfo>> models = io::ParseBopModelsInfo(data, "models_info.json");
  if (!models.ok()) return models.status();
  for (const auto& [obj_id, info] : *models) {
    PV_CHECK(obj_id > 0 && info.obj_id == obj_id);
    PV_CHECK_MSG(std::isfinite(info.diameter_m) && info.diameter_m > 0,
                 "obj " << obj_id << " diameter " << info.diameter_m);
    PV_CHECK_MSG(info.min_m.allFinite() && info.size_m.allFinite(), "obj " << obj_id << ": non-finite box");
    for (const geometry::Rigid3d& s : info.symmetries_discrete) PV_CHECK(Finite(s));
    for (const io::BopContinuousSymmetry& s : info.symmetries_continuous) {
      PV_CHECK(s.axis.allFinite() && s.offset_m.allFinite() && s.axis.norm() > 0);
    }
  }
  return util::Status::Ok();
}

util::Status RunBopTargets(std::string_view data) {
  const util::Result<std::vector<io::BopTarget>> targets = io::ParseBopTargets(data, "test_targets_bop19.json");
  return targets.status();
}

// --- PLY -----------------------------------------------------------------------------------------

// PCL reads PLY from a file only: one file per process, in memory (/dev/shm) when possible.
const fs::path& PlyScratchFile() {
  static const fs::path path = [] {
    std::error_code error;
    const fs::path folder = fs::is_directory("/dev/shm", error) ? fs::path("/dev/shm") : fs::temp_directory_path();
    return folder / ("posevote_fuzz_" + std::to_string(::getpid()) + ".ply");
  }();
  static const struct Remover {
    ~Remover() {
      std::error_code error;
      fs::remove(path, error);
    }
  } remover;
  return path;
}

util::Status RunPly(std::string_view data) {
  const fs::path& path = PlyScratchFile();
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(data.data(), static_cast<std::streamsize>(data.size()));
    PV_CHECK_MSG(out.good(), "cannot write " << path);
  }
  const util::Result<io::MeshData> mesh = io::ReadPly(path, {1.0, false});
  if (!mesh.ok()) return mesh.status();
  const Eigen::Index num_vertices = mesh->vertices.rows();
  PV_CHECK(num_vertices > 0 && mesh->vertices.allFinite());
  PV_CHECK(mesh->faces.rows() == 0 || (mesh->faces.minCoeff() >= 0 && mesh->faces.maxCoeff() < num_vertices));
  PV_CHECK(mesh->faces.rows() >= mesh->num_source_faces);
  PV_CHECK(mesh->normals.rows() == 0 || mesh->normals.rows() == num_vertices);
  PV_CHECK(mesh->colors.rows() == 0 || mesh->colors.rows() == num_vertices);
  PV_CHECK(mesh->texcoords.rows() == 0 || mesh->texcoords.rows() == num_vertices);
  return util::Status::Ok();
}

// --- results, keypoints ------------------------------------------------------------------------

util::Status RunResults(std::string_view data) {
  const util::Result<std::vector<io::BopResult>> results = io::ParseBopResults(data, "results.csv");
  if (!results.ok()) return results.status();
  for (const io::BopResult& r : *results) {
    PV_CHECK(r.scene_id >= 0 && r.im_id >= 0 && r.obj_id >= 0);
    PV_CHECK(std::isfinite(r.score) && std::isfinite(r.time_s) && Finite(r.cam_from_obj));
  }
  return util::Status::Ok();
}

util::Status RunKeypointsJson(std::string_view data) {
  const util::Result<io::KeypointSet> keypoints = io::ParseKeypointsJson(data, "keypoints.json");
  if (!keypoints.ok()) return keypoints.status();
  PV_CHECK(keypoints->keypoints.rows() > 0 && keypoints->keypoints.allFinite() && keypoints->center.allFinite());
  return util::Status::Ok();
}

util::Status RunKeypointsText(std::string_view data) {
  const util::Result<Points3d> keypoints = io::ParseKeypointsText(data, "keypoints.txt", 1.0);
  if (!keypoints.ok()) return keypoints.status();
  PV_CHECK(keypoints->rows() > 0 && keypoints->allFinite());
  return util::Status::Ok();
}

// --- plugin search path ------------------------------------------------------------------------

// POSEVOTE_PLUGIN_PATH's value, then (after kPartSeparator) the config's plugin_path, one folder
// per line: the search path is built and every folder on it scanned and loaded (the build
// tree's plugin folder is always on it) into a fresh registry.
util::Status RunPluginSearchPath(std::string_view data) {
  const std::vector<std::string_view> parts = SplitParts(data);
  const std::vector<std::string> config_path = parts.size() > 1 ? Lines(parts[1]) : std::vector<std::string>{};
  const char* previous = std::getenv("POSEVOTE_PLUGIN_PATH");
  const std::optional<std::string> saved = previous != nullptr ? std::optional<std::string>(previous) : std::nullopt;
  // An environment value ends at the first NUL byte.
  ::setenv("POSEVOTE_PLUGIN_PATH", std::string(parts[0]).c_str(), 1);
  const std::vector<std::string> search_path = plugin::PluginSearchPath(config_path);
  if (saved) {
    ::setenv("POSEVOTE_PLUGIN_PATH", saved->c_str(), 1);
  } else {
    ::unsetenv("POSEVOTE_PLUGIN_PATH");
  }
  std::set<std::string> seen;
  for (const std::string& folder : search_path) {
    PV_CHECK_MSG(!folder.empty() && seen.insert(folder).second, "search path entry '" << folder << "'");
  }
  plugin::Loader loader;
  plugin::Registry registry;
  return loader.LoadFolders(search_path, registry);
}

// A torch.save file (zip or legacy) with small budgets, so that a claimed size cannot make the
// fuzzer spend its memory: every tensor found must lie inside its storage, and the state_dict
// lookup must agree with the tree.
util::Status RunTorchFile(std::string_view data) {
  io::TorchReadLimits limits;
  limits.max_inflated_bytes = std::uint64_t{64} << 20;
  limits.max_values = std::uint64_t{1} << 20;
  auto file = io::ParseTorchFile(std::vector<std::uint8_t>(data.begin(), data.end()), "fuzz.pth", limits);
  if (!file.ok()) return file.status();
  const io::TorchFile& f = **file;
  PV_CHECK(f.root != nullptr);
  for (const io::TorchTensor& t : f.tensors) {
    PV_CHECK(t.storage >= 0 && static_cast<std::size_t>(t.storage) < f.storages.size());
    PV_CHECK(t.shape.size() == t.strides.size());
    const io::TorchStorage& s = f.storages[static_cast<std::size_t>(t.storage)];
    PV_CHECK(s.begin + s.nbytes <= s.buffer->size());
    if (t.numel() == 0) continue;
    std::int64_t last = t.offset;
    for (std::size_t d = 0; d < t.shape.size(); ++d) last += (t.shape[d] - 1) * t.strides[d];
    PV_CHECK(static_cast<std::size_t>(last + 1) * static_cast<std::size_t>(io::TorchDTypeSize(t.dtype)) <= s.nbytes);
    // Touch the last element: ASan finds a wrong bound here.
    volatile std::uint8_t byte = s.data()[static_cast<std::size_t>(last) * static_cast<std::size_t>(io::TorchDTypeSize(t.dtype))];
    (void)byte;
  }
  auto view = io::FindStateDict(f);
  if (view.ok()) {
    for (const auto& [name, tensor] : view->tensors) PV_CHECK(tensor != nullptr);
  }
  return util::Status();
}

// An .npy (bytes starting with numpy's magic) or an .npz (numpy.savez, savez_compressed) with a
// small inflation budget, so that a member's claimed size cannot make the fuzzer spend its
// memory: every array read must hold exactly numel × the element size bytes, and its last
// element is read back.
util::Status RunNpz(std::string_view data) {
  const auto check = [](const io::NpyArray& a) {
    std::int64_t numel = 1;
    for (const std::int64_t d : a.shape) {
      PV_CHECK(d >= 0);
      numel *= d;
    }
    PV_CHECK(numel == a.numel());
    PV_CHECK(a.data.size() == static_cast<std::size_t>(numel) * static_cast<std::size_t>(io::NpyDTypeSize(a.dtype)));
    if (numel == 0) return;
    // Touch the last element: ASan finds a wrong bound here.
    volatile double last = a.is_float() ? a.Real(numel - 1) : static_cast<double>(a.Integer(numel - 1));
    (void)last;
  };
  constexpr std::string_view kMagic = "\x93NUMPY";
  if (data.starts_with(kMagic)) {
    auto array = io::ParseNpy(reinterpret_cast<const std::uint8_t*>(data.data()), data.size(), "fuzz.npy");
    if (!array.ok()) return array.status();
    check(*array);
    return util::Status::Ok();
  }
  io::NpyReadLimits limits;
  limits.max_inflated_bytes = std::uint64_t{64} << 20;
  auto npz = io::ParseNpz(std::vector<std::uint8_t>(data.begin(), data.end()), "fuzz.npz", limits);
  if (!npz.ok()) return npz.status();
  for (const auto& [name, array] : npz->arrays) {
    PV_CHECK(npz->Find(name) != nullptr);
    check(array);
  }
  return util::Status::Ok();
}

constexpr std::array<Entry, 15> kEntries = {{
    {"yaml", "YAML text (ParseYamlString, EmitYaml round trip)", RunYaml},
    {"config", "pipeline config YAML, then --set override lines", RunConfig},
    {"bop_camera", "camera.json", RunBopCamera},
    {"bop_scene_camera", "scene_camera.json", RunBopSceneCamera},
    {"bop_scene_gt", "scene_gt.json (with the fixture's scene_camera.json)", RunBopSceneGt},
    {"bop_scene_gt_info", "scene_gt_info.json (with the fixture's scene_camera.json and scene_gt.json)",
     RunBopSceneGtInfo},
    {"bop_models_info", "models_info.json", RunBopModelsInfo},
    {"bop_targets", "test_targets_bop19.json", RunBopTargets},
    {"ply", "PLY model (ASCII or binary)", RunPly},
    {"results", "BOP'19 results CSV", RunResults},
    {"keypoints_json", "posevote keypoints JSON", RunKeypointsJson},
    {"keypoints_text", "reference keypoints text (x y z rows)", RunKeypointsText},
    {"plugin_search_path", "POSEVOTE_PLUGIN_PATH value, then config plugin_path lines", RunPluginSearchPath},
    {"torch_file", "a torch.save checkpoint (zip or legacy format)", RunTorchFile},
    {"npz", "a numpy .npy or .npz file (numpy.save, savez, savez_compressed)", RunNpz},
}};

}  // namespace

std::span<const Entry> Entries() { return kEntries; }

const Entry* FindEntry(std::string_view name) {
  for (const Entry& entry : kEntries) {
    if (entry.name == name) return &entry;
  }
  return nullptr;
}

}  // namespace posevote::fuzz
