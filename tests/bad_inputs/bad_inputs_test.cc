// The catalogue of bad inputs (issue #8, docs/reliability.md "The bad-input catalogue"): malformed
// configs, BOP datasets, models, images, cameras and degenerate frames, each through the real
// reader, parser or composed pipeline. For every case the test asserts the exact error category
// and that the message names the file or the field; a case that crashes, hangs (ctest timeout) or
// yields a pose without a failing status fails.
//
// Two tables:
//   - kConfigCases: pipeline config files and `--set` overrides. Config errors are util::Diagnostics
//     (FILE:LINE:COL: error: path: message), not a Status: the category asserted is "an error
//     diagnostic" with the exact dotted path (and the file it names), the message part it must hold.
//   - StatusCases(): everything else, as util::Status codes. Pipeline runs go through Outcome():
//     the Run status when it fails; else OK when it returned no pose at all, else the status of the
//     first pose, and kInternal ("a pose reported good") when any pose has an OK status, so that
//     such a pose fails its case whatever the case expected.
// The weights-file cases (torch) are in bad_weights_test.cc.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>
#include <vector>

#include "io/bop_fixture.h"
#include "io/io_test_util.h"
#include "posevote/eval/metrics.h"
#include "posevote/io/bop.h"
#include "posevote/io/keypoints.h"
#include "posevote/io/ply.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/synth/scene.h"
#include "posevote/plugin/loader.h"

namespace posevote {
namespace {

namespace fs = std::filesystem;
using io::testing::BopFixture;
using io::testing::TempDir;
using io::testing::WriteFile;
using util::StatusCode;

// One loader and registry for the binary: the build tree's plugins (as `posevote` loads them).
struct Plugins {
  plugin::Loader loader;
  plugin::Registry registry;
};
Plugins& GetPlugins() {
  static Plugins* plugins = new Plugins();
  return *plugins;
}

std::string OracleConfig() { return std::string(POSEVOTE_SOURCE_DIR) + "/configs/oracle.yaml"; }

// configs/oracle.yaml with `overrides`, composed; nullptr (and the diagnostics) on failure.
std::unique_ptr<pipeline::Pipeline> ComposeOracle(const std::vector<std::string>& overrides,
                                                  util::Diagnostics& diagnostics) {
  auto loaded =
      pipeline::LoadPipelineConfig(OracleConfig(), overrides, GetPlugins().loader, GetPlugins().registry, diagnostics);
  if (!loaded) return nullptr;
  return pipeline::Pipeline::Compose(loaded->options, GetPlugins().registry, diagnostics);
}

// ---- config files and --set overrides ------------------------------------------------------

struct ConfigCase {
  const char* name;
  std::optional<std::string> yaml;     // the file's text (nullopt: the file does not exist)
  std::vector<std::string> overrides;  // --set lines
  std::string path;                    // dotted path of the first error diagnostic
  std::string source;                  // the file the error is marked in: "config" (the case's file) or "--set"
  int line;                            // its line (0: not checked)
  std::string message_part;            // a part its message must hold
};

const char* const kGoodHead =
    "posevote: 1\npreprocess: {num_points: 500, normals: none, pyramid: {levels: 0}}\n"
    "predictor: {type: predictor/oracle}\nmask_filter: {enabled: false}\n";

std::string WithHead(const std::string& rest) { return std::string(kGoodHead) + rest; }

const std::vector<ConfigCase>& ConfigCases() {
  static const std::vector<ConfigCase> cases = {
      {"missing_file", std::nullopt, {}, "", "config", 0, "cannot open"},
      {"empty_file", "", {}, "", "config", 0, "empty"},
      {"unclosed_flow_map",
       "posevote: 1\npredictor: {type: predictor/oracle\nvoter: {type: voter/wvwv}\n",
       {},
       "",
       "config",
       0,
       ""},
      {"tab_indentation", "posevote: 1\npredictor:\n\ttype: predictor/oracle\n", {}, "", "config", 3, ""},
      {"duplicate_key",
       "posevote: 1\nvoter: {type: voter/wvwv}\nvoter: {type: voter/meanshift}\n",
       {},
       "voter",
       "config",
       3,
       "duplicate"},
      {"top_level_not_a_map", "- posevote: 1\n", {}, "", "config", 1, "map"},
      {"missing_version",
       "predictor: {type: predictor/oracle}\nvoter: {type: voter/wvwv}\n",
       {},
       "posevote",
       "config",
       0,
       "required"},
      {"unknown_version",
       "posevote: 7\npredictor: {type: predictor/oracle}\nvoter: {type: voter/wvwv}\n",
       {},
       "posevote",
       "config",
       1,
       "7"},
      {"missing_voter", "posevote: 1\npredictor: {type: predictor/oracle}\n", {}, "voter", "config", 0, "required"},
      {"unknown_top_level_key",
       WithHead("voter: {type: voter/wvwv}\nvotre: {type: voter/wvwv}\n"),
       {},
       "votre",
       "config",
       6,
       "unknown"},
      {"num_points_not_a_number",
       "posevote: 1\npreprocess: {num_points: many}\npredictor: {type: predictor/oracle}\n"
       "voter: {type: voter/wvwv}\n",
       {},
       "preprocess.num_points",
       "config",
       2,
       "expected an int"},
      {"num_points_negative",
       "posevote: 1\npreprocess: {num_points: -5}\npredictor: {type: predictor/oracle}\n"
       "voter: {type: voter/wvwv}\n",
       {},
       "preprocess.num_points",
       "config",
       2,
       "-5"},
      {"unknown_normals_choice",
       "posevote: 1\npreprocess: {normals: sobel}\npredictor: {type: predictor/oracle}\n"
       "voter: {type: voter/wvwv}\n",
       {},
       "preprocess.normals",
       "config",
       2,
       "sobel"},
      {"unknown_plugin", WithHead("voter: {type: voter/nope}\n"), {}, "voter.type", "config", 5, "voter/nope"},
      {"plugin_of_wrong_kind",
       WithHead("voter: {type: solver/kabsch}\n"),
       {},
       "voter.type",
       "config",
       5,
       "solver/kabsch"},
      {"unknown_plugin_param",
       WithHead("voter: {type: voter/wvwv, params: {top_kk: 3}}\n"),
       {},
       "voter.params.top_kk",
       "config",
       5,
       "unknown"},
      {"plugin_param_wrong_type",
       WithHead("voter: {type: voter/wvwv, params: {top_k: [1, 2]}}\n"),
       {},
       "voter.params.top_k",
       "config",
       5,
       "expected an int"},
      {"plugin_param_out_of_range",
       WithHead("voter: {type: voter/wvwv, params: {top_k: -1}}\n"),
       {},
       "voter.params.top_k",
       "config",
       5,
       "-1 is out of range"},
      {"set_without_equals",
       WithHead("voter: {type: voter/wvwv}\n"),
       {"voter.params.top_k"},
       "",
       "--set",
       0,
       "voter.params.top_k"},
      {"set_unknown_key",
       WithHead("voter: {type: voter/wvwv}\n"),
       {"preprocess.nmu_points=5"},
       "preprocess.nmu_points",
       "--set",
       0,
       "unknown"},
      {"set_wrong_type",
       WithHead("voter: {type: voter/wvwv}\n"),
       {"preprocess.seed=abc"},
       "preprocess.seed",
       "--set",
       0,
       "abc"},
      {"set_into_a_scalar", WithHead("voter: {type: voter/wvwv}\n"), {"posevote.x=1"}, "posevote", "--set", 0, ""},
      {"set_invalid_yaml_value",
       WithHead("voter: {type: voter/wvwv}\n"),
       {"voter={type: voter/wvwv"},
       "voter",
       "--set",
       0,
       ""},
      {"set_unknown_plugin",
       WithHead("voter: {type: voter/wvwv}\n"),
       {"solver.type=solver/nope"},
       "solver.type",
       "--set",
       0,
       "solver/nope"},
  };
  return cases;
}

class ConfigCatalogue : public ::testing::TestWithParam<ConfigCase> {};

TEST_P(ConfigCatalogue, IsAnErrorNamingTheFileAndTheField) {
  const ConfigCase& c = GetParam();
  TempDir dir;
  const fs::path file = dir / (std::string(c.name) + ".yaml");
  if (c.yaml) WriteFile(file, *c.yaml);
  util::Diagnostics diagnostics;
  std::optional<pipeline::LoadedConfig> loaded =
      pipeline::LoadPipelineConfig(file.string(), c.overrides, GetPlugins().loader, GetPlugins().registry, diagnostics);
  std::unique_ptr<pipeline::Pipeline> composed;
  if (loaded) composed = pipeline::Pipeline::Compose(loaded->options, GetPlugins().registry, diagnostics);
  ASSERT_EQ(composed, nullptr) << "the bad config composed";
  ASSERT_TRUE(diagnostics.has_errors()) << "refused without an error diagnostic";
  const util::Diagnostic* first = nullptr;
  for (const util::Diagnostic& d : diagnostics.entries()) {
    if (d.severity == util::Severity::kError) {
      first = &d;
      break;
    }
  }
  ASSERT_NE(first, nullptr);
  const std::string all = diagnostics.ToString();
  EXPECT_EQ(first->path, c.path) << all;
  if (c.source == "--set") {
    EXPECT_EQ(first->mark.file, "--set") << all;
  } else {
    EXPECT_EQ(first->mark.file, file.string()) << all;
  }
  if (c.line > 0) {
    EXPECT_EQ(first->mark.line, c.line) << all;
  }
  EXPECT_NE(first->message.find(c.message_part), std::string::npos)
      << "message should hold '" << c.message_part << "': " << all;
}

INSTANTIATE_TEST_SUITE_P(BadInputs, ConfigCatalogue, ::testing::ValuesIn(ConfigCases()),
                         [](const ::testing::TestParamInfo<ConfigCase>& test) { return std::string(test.param.name); });

// ---- everything with a Status --------------------------------------------------------------

struct StatusCase {
  const char* name;
  StatusCode code;
  std::vector<std::string> names;  // parts the message must hold: the file, the key or field
  // Runs the case in a fresh temporary folder. May replace the names' "{dir}" by the folder.
  std::function<util::Status(const fs::path& dir)> run;
};

// A pipeline result as one Status (file comment). A pose with an OK status is allowed only when it
// is correct: ADD(-S) error below 10% of the object's diameter against the frame's ground truth
// (the classic criterion, eval::IsCorrectByDiameter); then the outcome is OK with the message
// "N correct poses" (so that a case can assert that a pose came out), and any other pose reported
// good is kInternal. A frame without ground truth for the object makes every good pose wrong.
util::Status Outcome(const util::Result<pipeline::FrameResult>& result, const pipeline::Frame& frame,
                     const pipeline::ObjectSet& objects) {
  if (!result.ok()) return result.status();
  int correct = 0;
  for (const pipeline::PoseEstimate& pose : result->poses) {
    if (!pose.status.ok()) continue;
    const pipeline::ObjectModel& model = objects.at(pose.obj_id);
    double error = std::numeric_limits<double>::infinity();
    for (const pipeline::ObjectGroundTruth& truth : frame.ground_truth) {
      if (truth.obj_id == pose.obj_id) {
        error = eval::AddOrAddSError(model.vertices, pose.cam_from_obj, truth.cam_from_obj, model.symmetric);
      }
    }
    if (!eval::IsCorrectByDiameter(error, model.diameter)) {
      return util::Internal("object " + std::to_string(pose.obj_id) + ": a wrong pose reported good (ADD(-S) " +
                            std::to_string(error) + " m, diameter " + std::to_string(model.diameter) + " m)");
    }
    ++correct;
  }
  if (correct > 0) return {StatusCode::kOk, std::to_string(correct) + " correct poses"};
  if (result->poses.empty()) return util::Status::Ok();
  return result->poses.front().status;
}

template <typename T>
util::Status StatusOf(const util::Result<T>& result) {
  return result.ok() ? util::Status::Ok() : result.status();
}

// The io tests' BOP fixture written under `dir`, corrupted by `edit`, then opened and read the way
// `posevote eval` does: Open, every scene's ImageIds and ImageInfo, LoadFrame with masks, models.
util::Status OpenAndReadAll(const fs::path& dir, const std::function<void(BopFixture&)>& edit) {
  BopFixture fixture(dir / "bop");
  edit(fixture);
  auto dataset = io::BopDataset::Open(fixture.root());
  if (!dataset.ok()) return dataset.status();
  for (const auto& [obj_id, info] : dataset->model_infos()) {
    auto model = dataset->LoadModel(obj_id);
    if (!model.ok()) return model.status();
  }
  for (int scene_id : dataset->scene_ids()) {
    auto ids = dataset->ImageIds(scene_id);
    if (!ids.ok()) return ids.status();
    for (int im_id : *ids) {
      auto frame =
          dataset->LoadFrame(scene_id, im_id, {.rgb = true, .depth = true, .masks = true, .masks_visib = true});
      if (!frame.ok()) return frame.status();
    }
  }
  auto targets = dataset->LoadTargets();
  return StatusOf(targets);
}

// Problems that belong to no image (a key of scene_camera.json that is no image id, an entry of
// scene_gt.json for an image scene_camera.json lacks) leave every image usable: BopDataset keeps
// them for SceneDiagnostics and ValidateDataset, and io::ParseBopScene (the parser of the scene's
// files) returns the first one. So these cases read scene 1 of the edited fixture with it.
util::Status ParseScene1(const fs::path& dir, const std::function<void(BopFixture&)>& edit) {
  BopFixture fixture(dir / "bop");
  edit(fixture);
  auto camera = io::ReadBopCamera(fixture.root() / "camera.json");
  if (!camera.ok()) return camera.status();
  auto models = io::ReadBopModelsInfo(fixture.root() / "models" / "models_info.json");
  if (!models.ok()) return models.status();
  const fs::path folder = fixture.ScenePath(1);
  io::BopSceneText text{folder, io::testing::ReadFile(folder / "scene_camera.json"),
                        io::testing::ReadFile(folder / "scene_gt.json"),
                        io::testing::ReadFile(folder / "scene_gt_info.json")};
  return StatusOf(io::ParseBopScene(text, 1, *camera, *models));
}

// A mutation of one JSON document of the fixture, then the file written again.
std::function<void(BopFixture&)> EditCamera(std::function<void(nlohmann::json&)> edit) {
  return [edit](BopFixture& f) {
    edit(f.camera());
    f.WriteJson("camera.json", f.camera());
  };
}
std::function<void(BopFixture&)> EditModelsInfo(std::function<void(nlohmann::json&)> edit) {
  return [edit](BopFixture& f) {
    edit(f.models_info());
    f.WriteJson("models/models_info.json", f.models_info());
  };
}
std::function<void(BopFixture&)> EditScene(std::function<void(BopFixture&)> edit) {
  return [edit](BopFixture& f) {
    edit(f);
    f.WriteSceneJson(1);
  };
}
std::function<void(BopFixture&)> WriteRaw(std::string relative, std::string bytes) {
  return [relative, bytes](BopFixture& f) { WriteFile(f.root() / relative, bytes); };
}
std::function<void(BopFixture&)> WriteImageFile(std::string relative, cv::Mat image) {
  return [relative, image](BopFixture& f) { PV_CHECK(cv::imwrite((f.root() / relative).string(), image)); };
}
std::function<void(BopFixture&)> Remove(std::string relative) {
  return [relative](BopFixture& f) { PV_CHECK(fs::remove(f.root() / relative)); };
}

util::Status DatasetCase(const fs::path& dir, std::function<void(BopFixture&)> edit) {
  return OpenAndReadAll(dir, edit);
}

// PLY text with `vertex_lines` (x y z each) and faces.
std::string AsciiPly(const std::string& vertex_props, const std::vector<std::string>& vertex_lines,
                     const std::vector<std::string>& face_lines,
                     const std::string& face_prop = "property list uchar int vertex_indices\n") {
  std::string s = "ply\nformat ascii 1.0\nelement vertex " + std::to_string(vertex_lines.size()) + "\n" + vertex_props;
  if (!face_lines.empty() || !face_prop.empty()) {
    s += "element face " + std::to_string(face_lines.size()) + "\n" + face_prop;
  }
  s += "end_header\n";
  for (const std::string& l : vertex_lines) s += l + "\n";
  for (const std::string& l : face_lines) s += l + "\n";
  return s;
}
const char* const kXyz = "property float x\nproperty float y\nproperty float z\n";
const std::vector<std::string> kTetraVertices = {"0 0 0", "10 0 0", "0 10 0", "0 0 10"};
const std::vector<std::string> kTetraFaces = {"3 0 1 2", "3 0 1 3", "3 0 2 3", "3 1 2 3"};

util::Status PlyCase(const fs::path& dir, const std::string& bytes) {
  const fs::path path = WriteFile(dir / "obj_000001.ply", bytes);
  return StatusOf(io::ReadPly(path, {.scale = 0.001, .require_faces = true}));
}

// A binary little-endian tetrahedron cut after `keep` bytes of its body.
std::string TruncatedBinaryPly(std::size_t keep) {
  std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float "
      "z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n";
  std::string body;
  const float v[4][3] = {{0, 0, 0}, {10, 0, 0}, {0, 10, 0}, {0, 0, 10}};
  for (const auto& p : v) {
    for (float x : p) io::testing::AppendBytes(body, x, false);
  }
  const int f[4][3] = {{0, 1, 2}, {0, 1, 3}, {0, 2, 3}, {1, 2, 3}};
  for (const auto& face : f) {
    body.push_back(3);
    for (int i : face) io::testing::AppendBytes(body, i, false);
  }
  return header + body.substr(0, keep);
}

// ---- frames --------------------------------------------------------------------------------

// One seeded synthetic frame (320×240) of the first of three synthetic objects, and the objects.
struct SceneFixture {
  pipeline::ObjectSet objects;
  pipeline::Frame frame;
};
const SceneFixture& Scene() {
  static const SceneFixture* scene = [] {
    auto* s = new SceneFixture();
    auto objects = synth::MakeSyntheticObjects(3);
    PV_CHECK_MSG(objects.ok(), objects.status().ToString());
    s->objects = std::move(objects).value();
    synth::SyntheticSceneOptions options = synth::SceneOptionsForImage(320, 240);
    options.objects_per_frame = 1;
    auto frame = synth::RenderSyntheticFrame(s->objects, options, 7);
    PV_CHECK_MSG(frame.ok(), frame.status().ToString());
    s->frame = std::move(frame).value();
    return s;
  }();
  return *scene;
}

// The frame run through configs/oracle.yaml (with `overrides`) after `edit`.
util::Status RunOracle(const std::function<void(pipeline::Frame&)>& edit, std::vector<std::string> overrides = {}) {
  util::Diagnostics diagnostics;
  overrides.push_back("preprocess.num_points=2000");
  auto pipeline = ComposeOracle(overrides, diagnostics);
  if (pipeline == nullptr) return util::Internal("configs/oracle.yaml did not compose: " + diagnostics.ToString());
  pipeline::Frame frame = Scene().frame;
  frame.depth = frame.depth.clone();
  frame.rgb = frame.rgb.clone();
  frame.label_map = frame.label_map.clone();
  edit(frame);
  return Outcome(pipeline->Run(frame, Scene().objects), frame, Scene().objects);
}

// Keeps depth only where `keep(row, col)` holds (and the object is).
void KeepDepth(pipeline::Frame& frame, const std::function<bool(int, int, int)>& keep) {
  for (int r = 0; r < frame.depth.rows; ++r) {
    for (int c = 0; c < frame.depth.cols; ++c) {
      if (!keep(r, c, frame.label_map.at<int>(r, c))) frame.depth.at<float>(r, c) = 0;
    }
  }
}

// The object's pixels: the first (row, column) and the middle row of its silhouette.
std::pair<int, int> FirstObjectPixel(const pipeline::Frame& frame) {
  for (int r = 0; r < frame.label_map.rows; ++r) {
    for (int c = 0; c < frame.label_map.cols; ++c) {
      if (frame.label_map.at<int>(r, c) > 0) return {r, c};
    }
  }
  return {-1, -1};
}
int MiddleObjectRow(const pipeline::Frame& frame) {
  int lo = frame.label_map.rows, hi = -1;
  for (int r = 0; r < frame.label_map.rows; ++r) {
    for (int c = 0; c < frame.label_map.cols; ++c) {
      if (frame.label_map.at<int>(r, c) > 0) {
        lo = std::min(lo, r);
        hi = std::max(hi, r);
      }
    }
  }
  return (lo + hi) / 2;
}

// The object's model fields (keypoints + center) and votes made from `points` (camera frame)
// toward the true keypoints of the frame's object, through the pipeline's own voter then solver.
util::Status VoteAndSolve(const std::vector<std::string>& overrides, const pipeline::VoteInput& votes) {
  util::Diagnostics diagnostics;
  auto pipeline = ComposeOracle(overrides, diagnostics);
  if (pipeline == nullptr) return util::Internal("configs/oracle.yaml did not compose: " + diagnostics.ToString());
  const pipeline::ObjectModel& model = Scene().objects.at(votes.obj_id);
  const pipeline::PoseEstimate pose = pipeline->EstimatePose(votes, model, /*has_center=*/true);
  if (pose.status.ok()) return util::Internal("a pose reported good from degenerate votes");
  return pose.status;
}

// Votes of `points` for every field of object 1 at the identity pose shifted 1 m forward.
pipeline::VoteInput VotesFor(const Points3f& points, bool directions_only) {
  const pipeline::ObjectModel& model = Scene().objects.at(1);
  const Points3d fields = model.FieldPoints(true);
  pipeline::VoteInput in;
  in.obj_id = 1;
  in.points = points;
  in.offsets_have_magnitude = !directions_only;
  for (Eigen::Index f = 0; f < fields.rows(); ++f) {
    Points3f off(points.rows(), 3);
    const Eigen::RowVector3f kp = (fields.row(f) + Eigen::RowVector3d(0, 0, 1)).cast<float>();
    for (Eigen::Index i = 0; i < points.rows(); ++i) {
      off.row(i) = points.row(i) - kp;
      if (directions_only) off.row(i).normalize();
    }
    in.offsets.push_back(off);
  }
  return in;
}

// Keypoints for the solver directly: the object's fields at a pose, then edited.
util::Status SolveKeypoints(const std::function<void(Points3d& observed, Points3d& model)>& edit) {
  util::Diagnostics diagnostics;
  auto pipeline = ComposeOracle({}, diagnostics);
  if (pipeline == nullptr) return util::Internal("configs/oracle.yaml did not compose: " + diagnostics.ToString());
  Points3d model = Scene().objects.at(1).FieldPoints(true);
  Points3d observed = model;
  observed.col(2).array() += 1.0;
  edit(observed, model);
  pipeline::Keypoints keypoints;
  keypoints.positions = observed;
  keypoints.field_status.assign(static_cast<std::size_t>(observed.rows()), util::Status::Ok());
  keypoints.spread_m.assign(static_cast<std::size_t>(observed.rows()), 0.001);
  keypoints.inlier_counts.assign(static_cast<std::size_t>(observed.rows()), 10);
  return StatusOf(pipeline->solver().Solve(model, keypoints));
}

std::vector<StatusCase> StatusCases() {
  using J = nlohmann::json;
  const auto dataset = [](std::function<void(BopFixture&)> edit) {
    return [edit](const fs::path& dir) { return DatasetCase(dir, edit); };
  };
  const auto scene = [](std::function<void(BopFixture&)> edit) {
    return [edit](const fs::path& dir) { return ParseScene1(dir, edit); };
  };
  const auto ply = [](std::string bytes) { return [bytes](const fs::path& dir) { return PlyCase(dir, bytes); }; };
  const auto frame = [](std::function<void(pipeline::Frame&)> edit, std::vector<std::string> overrides = {}) {
    return [edit, overrides](const fs::path&) { return RunOracle(edit, overrides); };
  };
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<StatusCase> cases = {
      // --- datasets: camera.json ---
      {"camera_json_missing", StatusCode::kNotFound, {"camera"}, dataset(Remove("camera.json"))},
      {"camera_json_not_json", StatusCode::kParseError, {"camera.json", "invalid JSON"},
       dataset(WriteRaw("camera.json", "{\"fx\": 100, \"fy\": "))},
      {"camera_json_empty_file", StatusCode::kParseError, {"camera.json"}, dataset(WriteRaw("camera.json", ""))},
      {"camera_json_missing_width", StatusCode::kParseError, {"camera.json", "width"},
       dataset(EditCamera([](J& j) { j.erase("width"); }))},
      {"camera_json_negative_focal_length", StatusCode::kInvalidArgument, {"camera.json", "fx"},
       dataset(EditCamera([](J& j) { j["fx"] = -100.5; }))},
      {"camera_json_focal_length_a_string", StatusCode::kParseError, {"camera.json", "fy"},
       dataset(EditCamera([](J& j) { j["fy"] = "101.25"; }))},
      {"camera_json_zero_depth_scale", StatusCode::kInvalidArgument, {"camera.json", "depth_scale"},
       dataset(EditCamera([](J& j) { j["depth_scale"] = 0.0; }))},
      {"camera_json_number_overflow", StatusCode::kParseError, {"camera.json", "overflow"},
       dataset(WriteRaw("camera.json", "{\"cx\": 1e999, \"cy\": 1, \"fx\": 1, \"fy\": 1, \"width\": 32, \"height\": 24}"))},
      {"camera_json_zero_width", StatusCode::kInvalidArgument, {"camera.json", "width"},
       dataset(EditCamera([](J& j) { j["width"] = 0; }))},
      // --- datasets: models_info.json ---
      {"models_info_missing", StatusCode::kNotFound, {"models_info.json"}, dataset(Remove("models/models_info.json"))},
      {"models_info_not_an_object", StatusCode::kParseError, {"models_info.json"},
       dataset(WriteRaw("models/models_info.json", "[1, 2, 3]"))},
      {"models_info_key_not_an_id", StatusCode::kParseError, {"models_info.json", "abc"},
       dataset(EditModelsInfo([](J& j) { j["abc"] = j["1"]; }))},
      {"models_info_negative_diameter", StatusCode::kInvalidArgument, {"models_info.json", "diameter"},
       dataset(EditModelsInfo([](J& j) { j["2"]["diameter"] = -70.0; }))},
      {"models_info_missing_diameter", StatusCode::kParseError, {"models_info.json", "diameter"},
       dataset(EditModelsInfo([](J& j) { j["3"].erase("diameter"); }))},
      {"models_info_symmetry_15_numbers", StatusCode::kParseError, {"models_info.json", "symmetries_discrete"},
       dataset(EditModelsInfo([](J& j) { j["1"]["symmetries_discrete"][0].erase(15); }))},
      {"model_ply_missing", StatusCode::kNotFound, {"obj_000002.ply"}, dataset(Remove("models/obj_000002.ply"))},
      // --- datasets: scene_camera.json ---
      {"scene_camera_missing", StatusCode::kNotFound, {"000001", "scene_camera.json"},
       dataset(Remove("test/000001/scene_camera.json"))},
      {"scene_camera_truncated", StatusCode::kParseError, {"scene_camera.json"},
       dataset(WriteRaw("test/000001/scene_camera.json", "{\"0\": {\"cam_K\": [100.5, 0, 15.5,"))},
      {"scene_camera_cam_k_8_numbers", StatusCode::kParseError, {"scene_camera.json", "cam_K", "9"},
       dataset(EditScene([](BopFixture& f) { f.scene_camera(1)["0"]["cam_K"].erase(8); }))},
      {"scene_camera_negative_depth_scale", StatusCode::kInvalidArgument, {"scene_camera.json", "depth_scale"},
       dataset(EditScene([](BopFixture& f) { f.scene_camera(1)["1"]["depth_scale"] = -0.1; }))},
      {"scene_camera_image_id_not_a_number", StatusCode::kParseError, {"scene_camera.json", "x7"},
       scene(EditScene([](BopFixture& f) { f.scene_camera(1)["x7"] = f.scene_camera(1)["0"]; }))},
      // --- datasets: scene_gt.json ---
      {"scene_gt_rotation_6_numbers", StatusCode::kParseError, {"scene_gt.json", "cam_R_m2c", "9"},
       dataset(EditScene([](BopFixture& f) {
         J& r = f.scene_gt(1)["0"][0]["cam_R_m2c"];
         r = J(std::vector<double>(r.begin(), r.begin() + 6));
       }))},
      {"scene_gt_rotation_not_orthonormal", StatusCode::kInvalidArgument, {"scene_gt.json", "cam_R_m2c"},
       dataset(EditScene([](BopFixture& f) {
         for (J& x : f.scene_gt(1)["0"][1]["cam_R_m2c"]) x = 2.0 * x.get<double>();
       }))},
      {"scene_gt_unknown_object", StatusCode::kInvalidArgument, {"scene_gt.json", "obj_id", "99"},
       dataset(EditScene([](BopFixture& f) { f.scene_gt(1)["1"][0]["obj_id"] = 99; }))},
      {"scene_gt_translation_missing", StatusCode::kParseError, {"scene_gt.json", "cam_t_m2c"},
       dataset(EditScene([](BopFixture& f) { f.scene_gt(1)["0"][0].erase("cam_t_m2c"); }))},
      {"scene_gt_image_not_in_scene_camera", StatusCode::kNotFound, {"scene_gt.json", "42"},
       scene(EditScene([](BopFixture& f) { f.scene_gt(1)["42"] = f.scene_gt(1)["0"]; }))},
      // --- datasets: scene_gt_info.json ---
      {"scene_gt_info_bbox_3_numbers", StatusCode::kParseError, {"scene_gt_info.json", "bbox_obj", "4"},
       dataset(EditScene([](BopFixture& f) { f.scene_gt_info(1)["0"][0]["bbox_obj"].erase(3); }))},
      {"scene_gt_info_fewer_entries_than_scene_gt", StatusCode::kParseError, {"scene_gt_info.json", "\"0\""},
       dataset(EditScene([](BopFixture& f) { f.scene_gt_info(1)["0"].erase(1); }))},
      {"scene_gt_info_not_json", StatusCode::kParseError, {"scene_gt_info.json"},
       dataset(WriteRaw("test/000001/scene_gt_info.json", "not json at all"))},
      // --- datasets: targets ---
      {"targets_missing", StatusCode::kNotFound, {"test_targets_bop19.json"}, dataset(Remove("test_targets_bop19.json"))},
      {"targets_entry_without_im_id", StatusCode::kParseError, {"test_targets_bop19.json", "im_id"},
       dataset([](BopFixture& f) {
         f.targets()[0].erase("im_id");
         f.WriteJson("test_targets_bop19.json", f.targets());
       })},
      // --- images (through BopDataset::LoadFrame) ---
      {"rgb_missing", StatusCode::kNotFound, {"000001", "rgb", "000000.png"}, dataset(Remove("test/000001/rgb/000000.png"))},
      {"rgb_empty_file", StatusCode::kParseError, {"rgb", "000001.png"}, dataset(WriteRaw("test/000001/rgb/000001.png", ""))},
      {"depth_not_an_image", StatusCode::kParseError, {"depth", "000005.png"},
       dataset(WriteRaw("test/000001/depth/000005.png", "GIF89a this is not a png"))},
      {"depth_8_bit", StatusCode::kInvalidArgument, {"depth", "000000.png", "16-bit"},
       dataset(WriteImageFile("test/000001/depth/000000.png", cv::Mat(BopFixture::kHeight, BopFixture::kWidth, CV_8UC1,
                                                                      cv::Scalar(7))))},
      {"depth_three_channels", StatusCode::kInvalidArgument, {"depth", "000001.png"},
       dataset(WriteImageFile("test/000001/depth/000001.png", cv::Mat(BopFixture::kHeight, BopFixture::kWidth, CV_16UC3,
                                                                      cv::Scalar(7, 8, 9))))},
      {"rgb_wrong_size", StatusCode::kInvalidArgument, {"000000.png", "16"},
       dataset(WriteImageFile("test/000001/rgb/000000.png", cv::Mat(12, 16, CV_8UC3, cv::Scalar(1, 2, 3))))},
      {"mask_visib_missing", StatusCode::kNotFound, {"mask_visib", "000000_000001.png"},
       dataset(Remove("test/000001/mask_visib/000000_000001.png"))},
      {"mask_wrong_size", StatusCode::kInvalidArgument, {"mask", "000001_000000.png"},
       dataset(WriteImageFile("test/000001/mask/000001_000000.png", cv::Mat(5, 5, CV_8UC1, cv::Scalar(255))))},
      // --- models (io::ReadPly) ---
      {"ply_empty_file", StatusCode::kParseError, {"obj_000001.ply"}, ply("")},
      {"ply_not_a_ply", StatusCode::kParseError, {"obj_000001.ply", "ply"}, ply("solid cube\nfacet normal 0 0 1\n")},
      {"ply_truncated_ascii", StatusCode::kParseError, {"obj_000001.ply"},
       ply(AsciiPly(kXyz, kTetraVertices, kTetraFaces).substr(0, 150))},
      {"ply_truncated_binary", StatusCode::kParseError, {"obj_000001.ply"}, ply(TruncatedBinaryPly(40))},
      {"ply_no_faces", StatusCode::kFailedPrecondition, {"obj_000001.ply", "face"}, ply(AsciiPly(kXyz, kTetraVertices, {}, ""))},
      {"ply_zero_faces", StatusCode::kFailedPrecondition, {"obj_000001.ply", "face"}, ply(AsciiPly(kXyz, kTetraVertices, {}))},
      {"ply_nan_vertex", StatusCode::kInvalidArgument, {"obj_000001.ply:12", "non-finite"},
       ply(AsciiPly(kXyz, {"0 0 0", "10 0 0", "nan 10 0", "0 0 10"}, kTetraFaces))},
      {"ply_x_is_a_list", StatusCode::kParseError, {"obj_000001.ply", "x"},
       ply(AsciiPly("property list uchar float x\nproperty float y\nproperty float z\n", kTetraVertices, kTetraFaces))},
      {"ply_face_indices_are_floats", StatusCode::kParseError, {"obj_000001.ply", "vertex_indices"},
       ply(AsciiPly(kXyz, kTetraVertices, kTetraFaces, "property list uchar float vertex_indices\n"))},
      {"ply_face_index_out_of_range", StatusCode::kInvalidArgument, {"obj_000001.ply:15", "vertex 4"},
       ply(AsciiPly(kXyz, kTetraVertices, {"3 0 1 2", "3 0 1 4", "3 0 2 3", "3 1 2 3"}))},
      {"ply_no_z", StatusCode::kParseError, {"obj_000001.ply", "z"},
       ply(AsciiPly("property float x\nproperty float y\n", {"0 0", "1 0", "0 1", "1 1"}, kTetraFaces))},
      {"ply_missing_file", StatusCode::kNotFound, {"obj_000009.ply"},
       [](const fs::path& dir) { return StatusOf(io::ReadPly(dir / "obj_000009.ply")); }},
      {"keypoints_file_of_another_count", StatusCode::kInvalidArgument, {"obj_000001_keypoints.json", "8"},
       [](const fs::path& dir) {
         BopFixture fixture(dir / "bop");
         const fs::path models = fixture.root() / "models";
         io::KeypointSet set;
         set.obj_id = 1;
         set.keypoints = Points3d::Random(3, 3);
         set.center = Eigen::Vector3d::Zero();
         PV_RETURN_IF_ERROR(io::WriteKeypointsJson(models / "obj_000001_keypoints.json", set));
         return StatusOf(pipeline::LoadObjectModels(models, 8));
       }},
      {"keypoints_file_not_json", StatusCode::kParseError, {"obj_000002_keypoints.json"},
       [](const fs::path& dir) {
         BopFixture fixture(dir / "bop");
         const fs::path models = fixture.root() / "models";
         WriteFile(models / "obj_000002_keypoints.json", "{\"obj_id\": 2, \"keypoints\": [[0, 0");
         return StatusOf(pipeline::LoadObjectModels(models, 3));
       }},
      // --- camera files on their own (io::ReadBopCamera, as `posevote run --camera`) ---
      {"camera_file_missing", StatusCode::kNotFound, {"no_camera.json"},
       [](const fs::path& dir) { return StatusOf(io::ReadBopCamera(dir / "no_camera.json")); }},
      {"camera_file_cam_k_not_a_list", StatusCode::kParseError, {"cam.json", "cam_K"},
       [](const fs::path& dir) {
         return StatusOf(io::ReadBopCamera(WriteFile(dir / "cam.json", "{\"cam_K\": 5, \"width\": 8, \"height\": 6}")));
       }},
      {"camera_file_nan_principal_point", StatusCode::kParseError, {"cam.json", "cx"},
       [](const fs::path& dir) {
         return StatusOf(io::ReadBopCamera(
             WriteFile(dir / "cam.json", "{\"fx\": 1, \"fy\": 1, \"cx\": NaN, \"cy\": 1, \"width\": 8, \"height\": 6}")));
       }},
      // --- frames through the composed pipeline (configs/oracle.yaml: predictor/oracle, wvwv, kabsch) ---
      {"frame_all_zero_depth", StatusCode::kDegenerate, {"depth", "no valid pixel"},
       frame([](pipeline::Frame& f) { f.depth.setTo(0); })},
      {"frame_nan_depth", StatusCode::kDegenerate, {"depth", "no valid pixel"},
       frame([nan](pipeline::Frame& f) { f.depth.setTo(nan); })},
      {"frame_negative_depth", StatusCode::kDegenerate, {"depth", "no valid pixel"},
       frame([](pipeline::Frame& f) { f.depth.setTo(-1.0); })},
      {"frame_depth_in_millimetre_units", StatusCode::kInvalidArgument, {"depth", "CV_32FC1"},
       frame([](pipeline::Frame& f) { f.depth.convertTo(f.depth, CV_16UC1, 1000.0); })},
      {"frame_empty_depth", StatusCode::kInvalidArgument, {"depth"}, frame([](pipeline::Frame& f) { f.depth = cv::Mat(); })},
      {"frame_depth_size_differs_from_camera", StatusCode::kInvalidArgument, {"depth", "160"},
       frame([](pipeline::Frame& f) { cv::resize(f.depth, f.depth, cv::Size(160, 120), 0, 0, cv::INTER_NEAREST); })},
      {"frame_zero_focal_length", StatusCode::kInvalidArgument, {"focal"},
       frame([](pipeline::Frame& f) { f.camera.fx = 0; })},
      {"frame_nan_focal_length", StatusCode::kInvalidArgument, {"focal"},
       frame([](pipeline::Frame& f) { f.camera.fy = std::nan(""); })},
      {"frame_without_label_map", StatusCode::kFailedPrecondition, {"predictor/oracle", "synthetic_7"},
       frame([](pipeline::Frame& f) { f.label_map = cv::Mat(); })},
      {"frame_no_object_visible", StatusCode::kOk, {},
       frame([](pipeline::Frame& f) {
         f.label_map.setTo(0);
         f.ground_truth.clear();
       })},
      {"frame_only_background_depth", StatusCode::kOk, {},
       frame([](pipeline::Frame& f) { KeepDepth(f, [](int, int, int label) { return label == 0; }); })},
      {"frame_one_object_point", StatusCode::kDegenerate, {"object 1"},
       frame([](pipeline::Frame& f) {
         const auto [row, col] = FirstObjectPixel(f);
         KeepDepth(f, [row, col](int r, int c, int) { return r == row && c == col; });
       })},
      {"frame_one_object_point_directions_only", StatusCode::kDegenerate, {"object 1"},
       frame(
           [](pipeline::Frame& f) {
             const auto [row, col] = FirstObjectPixel(f);
             KeepDepth(f, [row, col](int r, int c, int) { return r == row && c == col; });
           },
           {"predictor.params.directions_only=true"})},
      // One row of the object's pixels: collinear points, but each votes for the keypoints with
      // the oracle's (noisy) offsets, and lines from points of one line to one keypoint still meet
      // there; so the keypoints and the pose are determined, and the pose must be correct.
      {"frame_object_points_collinear", StatusCode::kOk, {"1 correct poses"},
       frame([](pipeline::Frame& f) {
         const int row = MiddleObjectRow(f);
         KeepDepth(f, [row](int r, int, int label) { return r == row && label > 0; });
       })},
      {"frame_object_points_collinear_directions_only", StatusCode::kOk, {"1 correct poses"},
       frame(
           [](pipeline::Frame& f) {
             const int row = MiddleObjectRow(f);
             KeepDepth(f, [row](int r, int, int label) { return r == row && label > 0; });
           },
           {"predictor.params.directions_only=true"})},
      // --- votes and keypoints straight into the voter and the solver ---
      {"votes_no_points", StatusCode::kDegenerate, {"object 1", "no points"},
       [](const fs::path&) { return VoteAndSolve({}, VotesFor(Points3f(0, 3), false)); }},
      {"votes_one_point", StatusCode::kDegenerate, {"object 1"},
       [](const fs::path&) {
         Points3f p(1, 3);
         p << 0.01f, 0.02f, 0.9f;
         return VoteAndSolve({}, VotesFor(p, true));
       }},
      {"votes_collinear_points_directions_along_the_line", StatusCode::kDegenerate, {"object 1"},
       [](const fs::path&) {
         // Points on a line, each voting along that line: every vote line is the same line.
         Points3f p(50, 3);
         for (int i = 0; i < 50; ++i) p.row(i) << 0.001f * static_cast<float>(i), 0.0f, 0.9f;
         pipeline::VoteInput in = VotesFor(p, true);
         for (Points3f& off : in.offsets) off.rowwise() = Eigen::RowVector3f(1, 0, 0);
         return VoteAndSolve({}, in);
       }},
      {"votes_collinear_points_meanshift", StatusCode::kDegenerate, {"object 1"},
       [](const fs::path&) {
         Points3f p(50, 3);
         for (int i = 0; i < 50; ++i) p.row(i) << 0.001f * static_cast<float>(i), 0.0f, 0.9f;
         pipeline::VoteInput in = VotesFor(p, false);
         for (Points3f& off : in.offsets) off.setConstant(std::numeric_limits<float>::quiet_NaN());
         return VoteAndSolve({"voter={type: voter/meanshift}"}, in);
       }},
      {"votes_offsets_of_another_length", StatusCode::kInvalidArgument, {"offsets[2]"},
       [](const fs::path&) {
         Points3f p = Points3f::Random(20, 3);
         pipeline::VoteInput in = VotesFor(p, false);
         in.offsets[2].conservativeResize(10, 3);
         return VoteAndSolve({}, in);
       }},
      {"votes_all_nan", StatusCode::kDegenerate, {"object 1"},
       [](const fs::path&) {
         pipeline::VoteInput in = VotesFor(Points3f::Random(20, 3), false);
         in.points.setConstant(std::numeric_limits<float>::quiet_NaN());
         return VoteAndSolve({}, in);
       }},
      {"keypoints_collinear", StatusCode::kDegenerate, {"collinear"},
       [](const fs::path&) {
         return SolveKeypoints([](Points3d& observed, Points3d& model) {
           for (Eigen::Index f = 0; f < model.rows(); ++f) {
             model.row(f) << 0.01 * static_cast<double>(f), 0, 0;
             observed.row(f) << 0.01 * static_cast<double>(f), 0, 1;
           }
         });
       }},
      {"keypoints_coincident", StatusCode::kDegenerate, {"coincident"},
       [](const fs::path&) {
         return SolveKeypoints([](Points3d& observed, Points3d&) { observed.rowwise() = Eigen::RowVector3d(0, 0, 1); });
       }},
      {"keypoints_two_fields", StatusCode::kDegenerate, {"3 correspondences", "2"},
       [](const fs::path&) {
         return SolveKeypoints([](Points3d& observed, Points3d& model) {
           observed.conservativeResize(2, 3);
           model.conservativeResize(2, 3);
         });
       }},
      {"keypoint_nan_marked_ok", StatusCode::kInvalidArgument, {"field 1"},
       [](const fs::path&) {
         return SolveKeypoints([](Points3d& observed, Points3d&) { observed(1, 0) = std::nan(""); });
       }},
  };
  return cases;
}

class StatusCatalogue : public ::testing::TestWithParam<StatusCase> {};

TEST_P(StatusCatalogue, HasTheExactCategoryAndNamesTheFileOrField) {
  const StatusCase& c = GetParam();
  TempDir dir;
  const util::Status status = c.run(dir.path());
  EXPECT_EQ(status.code(), c.code) << status.ToString();
  // kOk without parts: the pipeline gave no pose at all (Outcome's "N correct poses" is not that).
  if (c.code == StatusCode::kOk && c.names.empty()) {
    EXPECT_EQ(status.message(), "");
  }
  for (const std::string& part : c.names) {
    EXPECT_NE(status.message().find(part), std::string::npos)
        << "message should name '" << part << "': " << status.ToString();
  }
}

INSTANTIATE_TEST_SUITE_P(BadInputs, StatusCatalogue, ::testing::ValuesIn(StatusCases()),
                         [](const ::testing::TestParamInfo<StatusCase>& test) { return std::string(test.param.name); });

// The catalogue keeps its promised size.
TEST(Catalogue, HasAtLeastFortyCases) { EXPECT_GE(ConfigCases().size() + StatusCases().size(), 40u); }

}  // namespace
}  // namespace posevote
