// Tests of io/bop.h on a BOP dataset written by the test (bop_fixture.h): every field read back
// (camera, models_info, poses, gt info, depth in metres, images, masks, targets), lazy and
// thread-safe scene parsing, and a catalogue of malformed variants, each asserting the status
// code and that the message names the file and the key; then ValidateDataset on them.
#include "posevote/io/bop.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "bop_fixture.h"
#include "io_test_util.h"

namespace posevote::io {
namespace {

namespace fs = std::filesystem;
using testing::BopFixture;
using testing::FixtureGt;
using testing::FixtureImage;
using testing::StatusIs;
using testing::TempDir;
using testing::WriteFile;
using util::StatusCode;

BopDataset OpenOrDie(const fs::path& root, const BopDatasetOptions& options = {}) {
  util::Result<BopDataset> dataset = BopDataset::Open(root, options);
  PV_CHECK_MSG(dataset.ok(), dataset.status().ToString());
  return std::move(dataset).value();
}

bool SameImage(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(BopTest, OpensAndReadsDatasetLevelFiles) {
  const TempDir dir;
  const BopFixture fixture(dir.path());
  const BopDataset dataset = OpenOrDie(dir.path());
  EXPECT_EQ(dataset.camera_path(), dir / "camera.json");
  const geometry::CameraIntrinsics& k = dataset.camera().intrinsics;
  EXPECT_EQ(k.fx, 100.5);
  EXPECT_EQ(k.fy, 101.25);
  EXPECT_EQ(k.cx, 15.5);
  EXPECT_EQ(k.cy, 11.75);
  EXPECT_EQ(k.width, BopFixture::kWidth);
  EXPECT_EQ(k.height, BopFixture::kHeight);
  ASSERT_TRUE(dataset.camera().depth_scale.has_value());
  EXPECT_EQ(*dataset.camera().depth_scale, 0.1);
  EXPECT_EQ(dataset.scene_ids(), (std::vector<int>{1, 2}));

  const auto& models = dataset.model_infos();
  ASSERT_EQ(models.size(), 3u);
  const BopModelInfo& one = models.at(1);
  EXPECT_EQ(one.obj_id, 1);
  EXPECT_DOUBLE_EQ(one.diameter_m, 0.1205);
  EXPECT_DOUBLE_EQ(one.min_m.z(), -0.05025);
  EXPECT_DOUBLE_EQ(one.size_m.y(), 0.08);
  EXPECT_TRUE(one.symmetric());
  ASSERT_EQ(one.symmetries_discrete.size(), 1u);
  EXPECT_EQ(one.symmetries_discrete[0].rotation, Eigen::Vector3d(-1, -1, 1).asDiagonal().toDenseMatrix());
  EXPECT_DOUBLE_EQ(one.symmetries_discrete[0].translation.z(), 0.005);
  EXPECT_TRUE(one.BoxCenter().isApprox(Eigen::Vector3d(0, 0, 0)));
  const BopModelInfo& two = models.at(2);
  ASSERT_EQ(two.symmetries_continuous.size(), 1u);
  EXPECT_EQ(two.symmetries_continuous[0].axis, Eigen::Vector3d(0, 0, 1));
  EXPECT_DOUBLE_EQ(two.symmetries_continuous[0].offset_m.z(), 0.0025);
  EXPECT_FALSE(models.at(3).symmetric());

  util::Result<MeshData> model = dataset.LoadModel(2);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  EXPECT_EQ(model->vertices.rows(), 4);
  EXPECT_FLOAT_EQ(model->vertices(0, 0), 0.02f);  // 20 mm
  EXPECT_EQ(model->faces.rows(), 4);
  EXPECT_EQ(model->colors(1, 1), 255);
  EXPECT_TRUE(
      StatusIs(dataset.LoadModel(9).status(), StatusCode::kNotFound, {"models_info.json", "no object 9", "1..3"}));

  util::Result<std::vector<BopTarget>> targets = dataset.LoadTargets();
  ASSERT_TRUE(targets.ok()) << targets.status().ToString();
  ASSERT_EQ(targets->size(), 5u);
  EXPECT_EQ((*targets)[1].scene_id, 1);
  EXPECT_EQ((*targets)[1].im_id, 0);
  EXPECT_EQ((*targets)[1].obj_id, 3);
  EXPECT_EQ((*targets)[1].inst_count, 1);
}

TEST(BopTest, ReadsEveryAnnotation) {
  const TempDir dir;
  const BopFixture fixture(dir.path());
  const BopDataset dataset = OpenOrDie(dir.path());
  for (const testing::FixtureScene& scene : fixture.scenes()) {
    util::Result<std::vector<int>> ids = dataset.ImageIds(scene.scene_id);
    ASSERT_TRUE(ids.ok()) << ids.status().ToString();
    ASSERT_EQ(ids->size(), scene.images.size());
    for (const FixtureImage& expected : scene.images) {
      SCOPED_TRACE("scene " + std::to_string(scene.scene_id) + " image " + std::to_string(expected.im_id));
      util::Result<BopImageInfo> info = dataset.ImageInfo(scene.scene_id, expected.im_id);
      ASSERT_TRUE(info.ok()) << info.status().ToString();
      EXPECT_EQ(info->scene_id, scene.scene_id);
      EXPECT_EQ(info->im_id, expected.im_id);
      EXPECT_EQ(info->camera.fx, expected.fx);
      EXPECT_EQ(info->camera.fy, expected.fy);
      EXPECT_EQ(info->camera.cx, expected.cx);
      EXPECT_EQ(info->camera.cy, expected.cy);
      EXPECT_EQ(info->camera.width, BopFixture::kWidth);
      EXPECT_EQ(info->depth_scale, expected.depth_scale);
      EXPECT_TRUE(info->has_ground_truth);
      ASSERT_EQ(info->cam_from_world.has_value(), expected.has_world);
      if (expected.has_world) {
        EXPECT_EQ(info->cam_from_world->rotation, expected.world_rotation);
        EXPECT_EQ(info->cam_from_world->translation, expected.world_translation_mm * 0.001);
      }
      ASSERT_EQ(info->ground_truth.size(), expected.gts.size());
      for (std::size_t g = 0; g < expected.gts.size(); ++g) {
        const FixtureGt& want = expected.gts[g];
        const BopGroundTruth& got = info->ground_truth[g];
        EXPECT_EQ(got.obj_id, want.obj_id);
        EXPECT_EQ(got.cam_from_obj.rotation, want.rotation);  // bit for bit: JSON keeps doubles exactly
        EXPECT_EQ(got.cam_from_obj.translation, want.translation_mm * 0.001);
        ASSERT_TRUE(got.info.has_value());
        EXPECT_EQ(got.info->bbox_obj, want.bbox_obj);
        EXPECT_EQ(got.info->bbox_visib, want.bbox_visib);
        EXPECT_EQ(got.info->px_count_all, want.px_count_all);
        EXPECT_EQ(got.info->px_count_valid, want.px_count_valid);
        EXPECT_EQ(got.info->px_count_visib, want.px_count_visib);
        EXPECT_EQ(got.info->visib_fract, want.visib_fract);
      }
    }
  }
}

TEST(BopTest, LoadsImagesDepthAndMasks) {
  const TempDir dir;
  const BopFixture fixture(dir.path());
  const BopDataset dataset = OpenOrDie(dir.path());
  BopFrameOptions options;
  options.masks = true;
  options.masks_visib = true;
  for (const testing::FixtureScene& scene : fixture.scenes()) {
    for (const FixtureImage& expected : scene.images) {
      SCOPED_TRACE("scene " + std::to_string(scene.scene_id) + " image " + std::to_string(expected.im_id));
      util::Result<BopFrame> frame = dataset.LoadFrame(scene.scene_id, expected.im_id, options);
      ASSERT_TRUE(frame.ok()) << frame.status().ToString();
      EXPECT_EQ(frame->gray, scene.gray);
      ASSERT_EQ(frame->rgb.type(), CV_8UC3);
      cv::Mat want_rgb = expected.rgb;
      if (scene.gray) cv::cvtColor(expected.rgb, want_rgb, cv::COLOR_GRAY2RGB);
      EXPECT_TRUE(SameImage(frame->rgb, want_rgb));
      ASSERT_EQ(frame->depth.type(), CV_32FC1);
      ASSERT_EQ(frame->depth.size(), expected.depth.size());
      for (int r = 0; r < expected.depth.rows; ++r) {
        for (int c = 0; c < expected.depth.cols; ++c) {
          const std::uint16_t png = expected.depth.at<std::uint16_t>(r, c);
          const double metres = png * expected.depth_scale / 1000.0;
          const float got = frame->depth.at<float>(r, c);
          if (png == 0) {
            ASSERT_EQ(got, 0.0f);
          } else {
            // float has a 6e-8 relative rounding step, far inside the 1e-6 asked for.
            ASSERT_NEAR(got, metres, 1e-6 * metres) << r << "," << c;
          }
        }
      }
      EXPECT_EQ(frame->info.camera.width, BopFixture::kWidth);
      EXPECT_EQ(frame->info.camera.height, BopFixture::kHeight);
      ASSERT_EQ(frame->masks.size(), expected.gts.size());
      ASSERT_EQ(frame->masks_visib.size(), expected.gts.size());
      for (std::size_t g = 0; g < expected.gts.size(); ++g) {
        EXPECT_TRUE(SameImage(frame->masks[g], expected.gts[g].mask));
        EXPECT_TRUE(SameImage(frame->masks_visib[g], expected.gts[g].mask_visib));
      }
    }
  }
  // Only what is asked for is read.
  BopFrameOptions depth_only;
  depth_only.rgb = false;
  util::Result<BopFrame> frame = dataset.LoadFrame(1, 0, depth_only);
  ASSERT_TRUE(frame.ok());
  EXPECT_TRUE(frame->rgb.empty());
  EXPECT_FALSE(frame->depth.empty());
  EXPECT_TRUE(frame->masks.empty());
}

TEST(BopTest, OpenParsesNoSceneFile) {
  const TempDir dir;
  const BopFixture fixture(dir.path());
  for (const char* name : {"scene_camera.json", "scene_gt.json", "scene_gt_info.json"}) {
    WriteFile(fixture.ScenePath(1) / name, "not json at all");
  }
  util::Result<BopDataset> dataset = BopDataset::Open(dir.path());
  ASSERT_TRUE(dataset.ok()) << dataset.status().ToString();
  EXPECT_EQ(dataset->scene_ids(), (std::vector<int>{1, 2}));
  EXPECT_TRUE(StatusIs(dataset->ImageIds(1).status(), StatusCode::kParseError,
                       {(fixture.ScenePath(1) / "scene_camera.json").string() + ":1:", "invalid JSON"}));
  // The other scene is untouched.
  EXPECT_TRUE(dataset->LoadFrame(2, 3).ok());
}

TEST(BopTest, ScenesWithoutGroundTruth) {
  const TempDir dir;
  const BopFixture fixture(dir.path());
  fs::remove(fixture.ScenePath(2) / "scene_gt.json");
  fs::remove(fixture.ScenePath(2) / "scene_gt_info.json");
  const BopDataset dataset = OpenOrDie(dir.path());
  util::Result<BopImageInfo> info = dataset.ImageInfo(2, 0);
  ASSERT_TRUE(info.ok()) << info.status().ToString();
  EXPECT_FALSE(info->has_ground_truth);
  EXPECT_TRUE(info->ground_truth.empty());
  const util::Diagnostics diagnostics = ValidateDataset(dataset);
  EXPECT_FALSE(diagnostics.has_errors()) << diagnostics.ToString();
  EXPECT_NE(diagnostics.ToString().find("000002/scene_gt.json: warning: no ground truth"), std::string::npos)
      << diagnostics.ToString();
}

TEST(BopTest, ConcurrentFirstAccessParsesOnce) {
  const TempDir dir;
  const BopFixture fixture(dir.path());
  const BopDataset dataset = OpenOrDie(dir.path());
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (const testing::FixtureScene& scene : fixture.scenes()) {
        for (const FixtureImage& image : scene.images) {
          util::Result<BopFrame> frame = dataset.LoadFrame(scene.scene_id, image.im_id);
          if (!frame.ok() || frame->info.ground_truth.size() != image.gts.size()) ++failures;
        }
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(failures.load(), 0);
}

TEST(BopTest, CameraFileChoice) {
  const TempDir dir;
  BopFixture fixture(dir.path());
  fs::rename(dir / "camera.json", dir / "camera_primesense.json");
  // The only camera*.json.
  EXPECT_EQ(OpenOrDie(dir.path()).camera_path(), dir / "camera_primesense.json");
  fixture.camera()["fx"] = 7.0;
  fixture.WriteJson("camera_kinect.json", fixture.camera());
  EXPECT_TRUE(StatusIs(BopDataset::Open(dir.path()).status(), StatusCode::kNotFound,
                       {dir.path().string(), "several camera files (camera_kinect.json, camera_primesense.json)"}));
  // The split's type picks camera_TYPE.json; an explicit name wins.
  fs::rename(dir / "test", dir / "test_kinect");
  BopDatasetOptions options;
  options.split = "test_kinect";
  EXPECT_EQ(OpenOrDie(dir.path(), options).camera().intrinsics.fx, 7.0);
  options.camera_file = "camera_primesense.json";
  EXPECT_EQ(OpenOrDie(dir.path(), options).camera().intrinsics.fx, 100.5);
  options.camera_file = "camera_nope.json";
  EXPECT_TRUE(StatusIs(BopDataset::Open(dir.path(), options).status(), StatusCode::kNotFound,
                       {"camera_nope.json", "camera file not found"}));
}

// --- Malformed datasets ----------------------------------------------------------------------

// One corruption of the fixture and what it must do to one call.
struct Corruption {
  const char* name;
  std::function<void(BopFixture&)> corrupt;
  std::function<util::Status(const BopDataset&)> call;
  StatusCode code;
  std::string file;                // relative to the split folder; the message starts with its full path
  std::vector<std::string> parts;  // further parts of the message: the key and what is wrong
  std::function<util::Status(const BopDataset&)> still_ok;  // a call that must still succeed
};

util::Status Info(const BopDataset& d, int scene, int image) { return d.ImageInfo(scene, image).status(); }
util::Status Frame(const BopDataset& d, int scene, int image, bool masks = false) {
  BopFrameOptions options;
  options.masks = options.masks_visib = masks;
  return d.LoadFrame(scene, image, options).status();
}
util::Status Ids(const BopDataset& d, int scene) { return d.ImageIds(scene).status(); }

std::vector<Corruption> SceneCorruptions() {
  using nlohmann::json;
  return {
      {"short_rotation",
       [](BopFixture& f) {
         f.scene_gt(1)["0"][0]["cam_R_m2c"] = {1, 0, 0, 0, 1, 0};
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 0); },
       StatusCode::kParseError,
       "000001/scene_gt.json",
       {"key \"0\"[0].cam_R_m2c: expected 9 numbers, got 6"},
       [](const BopDataset& d) { return Frame(d, 1, 1); }},
      {"missing_translation",
       [](BopFixture& f) {
         f.scene_gt(1)["0"][1].erase("cam_t_m2c");
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Frame(d, 1, 0); },
       StatusCode::kParseError,
       "000001/scene_gt.json",
       {"key \"0\"[1].cam_t_m2c: required key is missing"},
       [](const BopDataset& d) { return Info(d, 1, 5); }},
      {"unknown_object",
       [](BopFixture& f) {
         f.scene_gt(1)["1"][0]["obj_id"] = 99;
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 1); },
       StatusCode::kInvalidArgument,
       "000001/scene_gt.json",
       {"key \"1\"[0].obj_id: unknown object id 99 (models_info.json lists 1..3)"},
       [](const BopDataset& d) { return Info(d, 1, 0); }},
      {"string_object",
       [](BopFixture& f) {
         f.scene_gt(2)["3"][0]["obj_id"] = "1";
         f.WriteSceneJson(2);
       },
       [](const BopDataset& d) { return Info(d, 2, 3); },
       StatusCode::kParseError,
       "000002/scene_gt.json",
       {"key \"3\"[0].obj_id: expected an integer, got a string"},
       [](const BopDataset& d) { return Info(d, 2, 0); }},
      {"not_a_rotation",
       [](BopFixture& f) {
         f.scene_gt(1)["0"][0]["cam_R_m2c"] = {2, 0, 0, 0, 2, 0, 0, 0, 2};
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 0); },
       StatusCode::kInvalidArgument,
       "000001/scene_gt.json",
       {"key \"0\"[0].cam_R_m2c: not a rotation matrix"},
       nullptr},
      {"bad_gt_json",
       [](BopFixture& f) {
         const std::string text = f.scene_gt(1).dump(1);
         WriteFile(f.ScenePath(1) / "scene_gt.json", text.substr(0, text.size() / 2));
       },
       [](const BopDataset& d) { return Ids(d, 1); },
       StatusCode::kParseError,
       "000001/scene_gt.json",
       {"invalid JSON"},
       [](const BopDataset& d) { return Frame(d, 2, 0, true); }},
      {"gt_not_object",
       [](BopFixture& f) { WriteFile(f.ScenePath(1) / "scene_gt.json", "[1, 2]"); },
       [](const BopDataset& d) { return Info(d, 1, 0); },
       StatusCode::kParseError,
       "000001/scene_gt.json",
       {"expected an object, got an array of 2"},
       nullptr},
      {"missing_scene_camera",
       [](BopFixture& f) { fs::remove(f.ScenePath(2) / "scene_camera.json"); },
       [](const BopDataset& d) { return Frame(d, 2, 0); },
       StatusCode::kNotFound,
       "000002/scene_camera.json",
       {"file not found"},
       [](const BopDataset& d) { return Frame(d, 1, 0); }},
      {"short_cam_k",
       [](BopFixture& f) {
         f.scene_camera(1)["5"]["cam_K"].erase(8);
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 5); },
       StatusCode::kParseError,
       "000001/scene_camera.json",
       {"key \"5\".cam_K: expected 9 numbers, got 8"},
       [](const BopDataset& d) { return Info(d, 1, 0); }},
      {"negative_depth_scale",
       [](BopFixture& f) {
         f.scene_camera(1)["1"]["depth_scale"] = -1;
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 1); },
       StatusCode::kInvalidArgument,
       "000001/scene_camera.json",
       {"key \"1\".depth_scale: must be positive, got -1"},
       nullptr},
      {"cam_model",
       [](BopFixture& f) {
         f.scene_camera(1)["0"].erase("cam_K");
         f.scene_camera(1)["0"]["cam_model"] = json::object();
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 0); },
       StatusCode::kParseError,
       "000001/scene_camera.json",
       {"key \"0\".cam_model: BOP24 camera models are not supported"},
       nullptr},
      {"half_world_pose",
       [](BopFixture& f) {
         f.scene_camera(1)["1"].erase("cam_t_w2c");
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 1); },
       StatusCode::kParseError,
       "000001/scene_camera.json",
       {"key \"1\".cam_t_w2c: required key is missing"},
       nullptr},
      {"skewed_cam_k",
       [](BopFixture& f) {
         f.scene_camera(1)["0"]["cam_K"][1] = 0.5;
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 0); },
       StatusCode::kInvalidArgument,
       "000001/scene_camera.json",
       {"key \"0\".cam_K: expected a pinhole matrix"},
       nullptr},
      {"image_key",
       [](BopFixture& f) {
         f.scene_camera(1)["abc"] = f.scene_camera(1)["0"];
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return util::Status(StatusCode::kParseError, d.SceneDiagnostics(1).ToString()); },
       StatusCode::kParseError,
       "000001/scene_camera.json",
       {"key \"abc\": expected an image id"},
       [](const BopDataset& d) { return Frame(d, 1, 0); }},
      {"duplicate_image_key",
       [](BopFixture& f) {
         f.scene_camera(1)["01"] = f.scene_camera(1)["1"];
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return util::Status(StatusCode::kParseError, d.SceneDiagnostics(1).ToString()); },
       StatusCode::kParseError,
       "000001/scene_camera.json",
       {"key \"1\": the image id appears twice"},
       [](const BopDataset& d) { return Frame(d, 1, 1); }},
      {"short_bbox",
       [](BopFixture& f) {
         f.scene_gt_info(1)["0"][0]["bbox_obj"] = {1, 2, 3};
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 0); },
       StatusCode::kParseError,
       "000001/scene_gt_info.json",
       {"key \"0\"[0].bbox_obj: expected 4 integers, got 3"},
       nullptr},
      {"info_length",
       [](BopFixture& f) {
         f.scene_gt_info(1)["0"].erase(1);
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 0); },
       StatusCode::kParseError,
       "000001/scene_gt_info.json",
       {"key \"0\": expected 2 entries (as in scene_gt.json), got 1"},
       nullptr},
      {"gt_lacks_image",
       [](BopFixture& f) {
         f.scene_gt(1).erase("5");
         f.WriteSceneJson(1);
       },
       [](const BopDataset& d) { return Info(d, 1, 5); },
       StatusCode::kParseError,
       "000001/scene_gt.json",
       {"key \"5\": the image of scene_camera.json has no entry in scene_gt.json"},
       [](const BopDataset& d) { return Info(d, 1, 1); }},
      {"missing_rgb",
       [](BopFixture& f) { fs::remove(f.ScenePath(1) / "rgb" / "000001.png"); },
       [](const BopDataset& d) { return Frame(d, 1, 1); },
       StatusCode::kNotFound,
       "000001/rgb/000001.png",
       {"image not found (also looked for .jpg, .jpeg, .tif and gray/)"},
       [](const BopDataset& d) { return Frame(d, 1, 0); }},
      {"missing_depth",
       [](BopFixture& f) { fs::remove(f.ScenePath(2) / "depth" / "000003.png"); },
       [](const BopDataset& d) { return Frame(d, 2, 3); },
       StatusCode::kNotFound,
       "000002/depth/000003.png",
       {"image not found"},
       [](const BopDataset& d) { return Info(d, 2, 3); }},
      {"unreadable_png",
       [](BopFixture& f) { WriteFile(f.ScenePath(1) / "depth" / "000000.png", "\x89PNG\r\n\x1a\n garbage"); },
       [](const BopDataset& d) { return Frame(d, 1, 0); },
       StatusCode::kParseError,
       "000001/depth/000000.png",
       {"PNG file cut short in its IHDR header"},
       [](const BopDataset& d) { return Frame(d, 1, 5); }},
      {"eight_bit_depth",
       [](BopFixture& f) {
         cv::imwrite((f.ScenePath(1) / "depth" / "000005.png").string(),
                     cv::Mat(BopFixture::kHeight, BopFixture::kWidth, CV_8UC1, cv::Scalar(3)));
       },
       [](const BopDataset& d) { return Frame(d, 1, 5); },
       StatusCode::kInvalidArgument,
       "000001/depth/000005.png",
       {"a depth image must be 16-bit single-channel, got 32×24 8UC1"},
       nullptr},
      {"depth_size",
       [](BopFixture& f) {
         cv::imwrite((f.ScenePath(1) / "depth" / "000005.png").string(), cv::Mat(10, 12, CV_16UC1, cv::Scalar(3)));
       },
       [](const BopDataset& d) { return Frame(d, 1, 5); },
       StatusCode::kInvalidArgument,
       "000001/depth/000005.png",
       {"image is 12×10, but", "rgb/000005.png is 32×24"},
       nullptr},
      {"missing_mask",
       [](BopFixture& f) { fs::remove(f.ScenePath(1) / "mask_visib" / "000000_000001.png"); },
       [](const BopDataset& d) { return Frame(d, 1, 0, true); },
       StatusCode::kNotFound,
       "000001/mask_visib/000000_000001.png",
       {"image not found"},
       [](const BopDataset& d) { return Frame(d, 1, 0, false); }},
  };
}

// --- Image headers: sizes are checked before anything is decoded -------------------------------

// A PNG signature and IHDR chunk claiming width × height (CRC zero; nothing after it).
std::string PngHeaderClaiming(std::uint32_t width, std::uint32_t height) {
  std::string bytes("\x89PNG\r\n\x1a\n", 8);
  const auto be32 = [&](std::uint32_t v) {
    for (int shift = 24; shift >= 0; shift -= 8) bytes += static_cast<char>((v >> shift) & 0xFF);
  };
  be32(13);
  bytes += "IHDR";
  be32(width);
  be32(height);
  bytes += std::string("\x10\x00\x00\x00\x00", 5);  // 16-bit gray, deflate, no filter, no interlace
  be32(0);
  return bytes;
}

// A big-endian TIFF whose first IFD gives ImageWidth and ImageLength as LONGs.
std::string BigEndianTiffClaiming(std::uint32_t width, std::uint32_t height) {
  std::string bytes("MM\0*", 4);
  const auto be = [&](std::uint32_t v, int size) {
    for (int shift = 8 * (size - 1); shift >= 0; shift -= 8) bytes += static_cast<char>((v >> shift) & 0xFF);
  };
  be(8, 4);  // IFD at offset 8
  be(2, 2);  // two entries
  for (const auto& [tag, value] : {std::pair{256u, width}, std::pair{257u, height}}) {
    be(tag, 2);
    be(4, 2);  // LONG
    be(1, 4);
    be(value, 4);
  }
  be(0, 4);
  return bytes;
}

util::Status LoadFrameOf(const fs::path& root) {
  util::Result<BopDataset> dataset = BopDataset::Open(root);
  if (!dataset.ok()) return dataset.status();
  return Frame(*dataset, 1, 0, true);
}

TEST(BopTest, ImageSizesAreCheckedOnTheHeaderBeforeDecoding) {
  struct Case {
    const char* name;
    std::function<void(BopFixture&)> corrupt;
    StatusCode code;
    std::string file;  // relative to the scene folder
    std::vector<std::string> parts;
  };
  const auto write_mat = [](const fs::path& path, const cv::Mat& image) {
    ASSERT_TRUE(cv::imwrite(path.string(), image));
  };
  const std::vector<Case> cases = {
      // Decoding this would need 20 GB (cv::imread refuses it with a raw assertion of its own).
      {"png_claiming_100000_squared",
       [](BopFixture& f) { WriteFile(f.ScenePath(1) / "rgb" / "000000.png", PngHeaderClaiming(100000, 100000)); },
       StatusCode::kInvalidArgument,
       "rgb/000000.png",
       {"PNG header gives 100000×100000 pixels, larger than the camera's 32×24", "camera.json", "not decoded"}},
      {"depth_png_claiming_32768_squared",
       [](BopFixture& f) { WriteFile(f.ScenePath(1) / "depth" / "000000.png", PngHeaderClaiming(32768, 32768)); },
       StatusCode::kInvalidArgument,
       "depth/000000.png",
       {"PNG header gives 32768×32768 pixels, larger than the camera's 32×24"}},
      {"png_one_pixel_wider_than_the_camera",
       [](BopFixture& f) { WriteFile(f.ScenePath(1) / "mask" / "000000_000000.png", PngHeaderClaiming(33, 24)); },
       StatusCode::kInvalidArgument,
       "mask/000000_000000.png",
       {"PNG header gives 33×24 pixels, larger than the camera's 32×24"}},
      // The camera allows it, the pixel limit (2^26) does not.
      {"png_over_the_pixel_limit",
       [](BopFixture& f) {
         f.camera()["width"] = 20000;
         f.camera()["height"] = 20000;
         f.WriteJson("camera.json", f.camera());
         WriteFile(f.ScenePath(1) / "rgb" / "000000.png", PngHeaderClaiming(10000, 8000));
       },
       StatusCode::kInvalidArgument,
       "rgb/000000.png",
       {"PNG header gives 10000×8000 pixels, more than the limit of 67108864", "not decoded"}},
      // A smaller image than the first one read: refused on its header too.
      {"mask_header_of_another_size",
       [](BopFixture& f) { WriteFile(f.ScenePath(1) / "mask_visib" / "000000_000000.png", PngHeaderClaiming(16, 12)); },
       StatusCode::kInvalidArgument,
       "mask_visib/000000_000000.png",
       {"image is 16×12, but", "rgb/000000.png is 32×24"}},
      {"png_header_then_garbage",
       [](BopFixture& f) {
         WriteFile(f.ScenePath(1) / "depth" / "000000.png", PngHeaderClaiming(32, 24) + "not a zlib stream");
       },
       StatusCode::kParseError,
       "depth/000000.png",
       {"cannot decode the image"}},
      {"png_zero_width",
       [](BopFixture& f) { WriteFile(f.ScenePath(1) / "depth" / "000000.png", PngHeaderClaiming(0, 24)); },
       StatusCode::kParseError,
       "depth/000000.png",
       {"PNG header gives an invalid size 0×24"}},
      {"big_endian_tiff_claiming_100000_squared",
       [](BopFixture& f) {
         fs::remove(f.ScenePath(1) / "depth" / "000000.png");
         WriteFile(f.ScenePath(1) / "depth" / "000000.tif", BigEndianTiffClaiming(100000, 100000));
       },
       StatusCode::kInvalidArgument,
       "depth/000000.tif",
       {"TIFF header gives 100000×100000 pixels, larger than the camera's 32×24"}},
      {"jpeg_larger_than_the_camera",
       [&](BopFixture& f) {
         fs::remove(f.ScenePath(1) / "rgb" / "000000.png");
         write_mat(f.ScenePath(1) / "rgb" / "000000.jpg", cv::Mat(48, 64, CV_8UC3, cv::Scalar(1, 2, 3)));
       },
       StatusCode::kInvalidArgument,
       "rgb/000000.jpg",
       {"JPEG header gives 64×48 pixels, larger than the camera's 32×24"}},
      {"tiff_larger_than_the_camera",
       [&](BopFixture& f) {
         fs::remove(f.ScenePath(1) / "depth" / "000000.png");
         write_mat(f.ScenePath(1) / "depth" / "000000.tif", cv::Mat(48, 64, CV_16UC1, cv::Scalar(7)));
       },
       StatusCode::kInvalidArgument,
       "depth/000000.tif",
       {"TIFF header gives 64×48 pixels, larger than the camera's 32×24"}},
      {"not_an_image_format",
       [](BopFixture& f) { WriteFile(f.ScenePath(1) / "rgb" / "000000.png", "BM this is a bitmap header"); },
       StatusCode::kParseError,
       "rgb/000000.png",
       {"not a PNG, JPEG or TIFF image"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const TempDir dir;
    BopFixture fixture(dir.path());
    c.corrupt(fixture);
    const util::Status status = LoadFrameOf(dir.path());
    std::vector<std::string> parts = c.parts;
    parts.push_back((fixture.ScenePath(1) / c.file).string());
    EXPECT_TRUE(StatusIs(status, c.code, parts));
    EXPECT_EQ(status.message().find("OpenCV"), std::string::npos) << status.message();
  }
}

// JPEG and TIFF files of the camera's size load: the header readers agree with OpenCV's decoders.
TEST(BopTest, JpegAndTiffFramesOfTheCamerasSizeLoad) {
  const TempDir dir;
  BopFixture fixture(dir.path());
  const fs::path scene = fixture.ScenePath(1);
  cv::Mat bgr = cv::imread((scene / "rgb" / "000000.png").string(), cv::IMREAD_COLOR);
  cv::Mat depth = cv::imread((scene / "depth" / "000000.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(bgr.empty());
  fs::remove(scene / "rgb" / "000000.png");
  fs::remove(scene / "depth" / "000000.png");
  // A JPEG with an APP0 segment and comment before its frame header (skipped by their lengths).
  std::vector<uchar> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", bgr, jpeg));
  const std::string comment("\xFF\xFE\x00\x07hello", 9);  // COM segment, length 7
  std::string bytes(jpeg.begin(), jpeg.end());
  bytes.insert(2, comment);
  WriteFile(scene / "rgb" / "000000.jpeg", bytes);
  ASSERT_TRUE(cv::imwrite((scene / "depth" / "000000.tif").string(), depth));
  util::Result<BopDataset> dataset = BopDataset::Open(dir.path());
  ASSERT_TRUE(dataset.ok()) << dataset.status().ToString();
  util::Result<BopFrame> frame = dataset->LoadFrame(1, 0, {});
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_EQ(frame->rgb.size(), cv::Size(BopFixture::kWidth, BopFixture::kHeight));
  EXPECT_EQ(frame->depth.size(), cv::Size(BopFixture::kWidth, BopFixture::kHeight));
}

TEST(BopTest, MalformedScenesFailOnlyWhatTheyTouch) {
  for (const Corruption& c : SceneCorruptions()) {
    SCOPED_TRACE(c.name);
    const TempDir dir;
    BopFixture fixture(dir.path());
    c.corrupt(fixture);
    util::Result<BopDataset> dataset = BopDataset::Open(dir.path());
    ASSERT_TRUE(dataset.ok()) << dataset.status().ToString();
    const std::string file = (dir / "test" / c.file).string();
    std::vector<std::string> parts = c.parts;
    parts.push_back(file);
    const util::Status status = c.call(*dataset);
    EXPECT_TRUE(StatusIs(status, c.code, parts));
    EXPECT_EQ(status.message().rfind(file, 0), 0u) << status.message();
    if (c.still_ok) {
      const util::Status ok = c.still_ok(*dataset);
      EXPECT_TRUE(ok.ok()) << ok.ToString();
    }
    // Validation finds it too (images decoded, masks checked), naming the same file.
    BopValidateOptions options;
    options.decode_images = true;
    options.check_masks = true;
    const util::Diagnostics diagnostics = ValidateDataset(*dataset, options);
    EXPECT_TRUE(diagnostics.has_errors());
    EXPECT_NE(diagnostics.ToString().find(file), std::string::npos) << diagnostics.ToString();
  }
}

TEST(BopTest, MalformedDatasetLevelFilesFailOpen) {
  using nlohmann::json;
  struct Case {
    const char* name;
    std::function<void(BopFixture&)> corrupt;
    BopDatasetOptions options;
    StatusCode code;
    std::vector<std::string> parts;
  };
  BopDatasetOptions val;
  val.split = "val";
  const Case cases[] = {
      {"no_camera",
       [](BopFixture& f) { fs::remove(f.root() / "camera.json"); },
       {},
       StatusCode::kNotFound,
       {"no camera.json"}},
      {"camera_without_fx",
       [](BopFixture& f) {
         f.camera().erase("fx");
         f.WriteJson("camera.json", f.camera());
       },
       {},
       StatusCode::kParseError,
       {"camera.json: key fx: required key is missing"}},
      {"camera_width",
       [](BopFixture& f) {
         f.camera()["width"] = 0;
         f.WriteJson("camera.json", f.camera());
       },
       {},
       StatusCode::kInvalidArgument,
       {"camera.json: key width: must be positive, got 0"}},
      {"camera_json",
       [](BopFixture& f) { WriteFile(f.root() / "camera.json", "{\"fx\": 1,\n\"fy\": }"); },
       {},
       StatusCode::kParseError,
       {"camera.json:2:7:", "invalid JSON"}},
      {"no_models_info",
       [](BopFixture& f) { fs::remove(f.root() / "models" / "models_info.json"); },
       {},
       StatusCode::kNotFound,
       {"models/models_info.json: file not found"}},
      {"diameter_string",
       [](BopFixture& f) {
         f.models_info()["2"]["diameter"] = "70";
         f.WriteJson("models/models_info.json", f.models_info());
       },
       {},
       StatusCode::kParseError,
       {"models_info.json: key \"2\".diameter: expected a number, got a string"}},
      {"bad_symmetry",
       [](BopFixture& f) {
         f.models_info()["1"]["symmetries_discrete"][0][15] = 2;
         f.WriteJson("models/models_info.json", f.models_info());
       },
       {},
       StatusCode::kInvalidArgument,
       {"models_info.json: key \"1\".symmetries_discrete[0]: expected a rigid 4×4 transform"}},
      {"zero_axis",
       [](BopFixture& f) {
         f.models_info()["2"]["symmetries_continuous"][0]["axis"] = {0, 0, 0};
         f.WriteJson("models/models_info.json", f.models_info());
       },
       {},
       StatusCode::kInvalidArgument,
       {"key \"2\".symmetries_continuous[0].axis: the axis must not be zero"}},
      {"object_key",
       [](BopFixture& f) {
         f.models_info()["zero"] = f.models_info()["1"];
         f.WriteJson("models/models_info.json", f.models_info());
       },
       {},
       StatusCode::kParseError,
       {"models_info.json: key \"zero\": expected an object id"}},
      {"no_split",
       [](BopFixture&) {},
       val,
       StatusCode::kNotFound,
       {"val: split folder not found (folders here: test, train)"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const TempDir dir;
    BopFixture fixture(dir.path());
    c.corrupt(fixture);
    std::vector<std::string> parts = c.parts;
    parts.push_back(dir.path().string());
    EXPECT_TRUE(StatusIs(BopDataset::Open(dir.path(), c.options).status(), c.code, parts));
    const util::Diagnostics diagnostics = ValidateDataset(dir.path(), c.options);
    EXPECT_EQ(diagnostics.num_errors(), 1u) << diagnostics.ToString();
  }
  const TempDir dir;
  EXPECT_TRUE(StatusIs(BopDataset::Open(dir / "nowhere").status(), StatusCode::kNotFound,
                       {"nowhere: dataset folder not found"}));
}

TEST(BopTest, UnknownScenesAndImages) {
  const TempDir dir;
  const BopFixture fixture(dir.path());
  const BopDataset dataset = OpenOrDie(dir.path());
  EXPECT_TRUE(StatusIs(dataset.ImageIds(7).status(), StatusCode::kNotFound, {"no scene 000007"}));
  EXPECT_TRUE(StatusIs(dataset.LoadFrame(1, 4).status(), StatusCode::kNotFound,
                       {"000001/scene_camera.json: key \"4\": no such image in this scene"}));
}

TEST(BopTest, TargetsFile) {
  const TempDir dir;
  BopFixture fixture(dir.path());
  fixture.targets()[1].erase("im_id");
  fixture.WriteJson("test_targets_bop19.json", fixture.targets());
  EXPECT_TRUE(StatusIs(ReadBopTargets(dir / "test_targets_bop19.json").status(), StatusCode::kParseError,
                       {"test_targets_bop19.json: key [1].im_id: required key is missing"}));
  const std::vector<nlohmann::json> bop24 = {{{"scene_id", 1}, {"im_id", 5}}};
  WriteFile(dir / "test_targets_bop24.json", nlohmann::json(bop24).dump());
  util::Result<std::vector<BopTarget>> targets = OpenOrDie(dir.path()).LoadTargets("test_targets_bop24.json");
  ASSERT_TRUE(targets.ok()) << targets.status().ToString();
  ASSERT_EQ(targets->size(), 1u);
  EXPECT_EQ((*targets)[0].im_id, 5);
  EXPECT_EQ((*targets)[0].obj_id, 0);
}

// --- Validation ------------------------------------------------------------------------------

TEST(BopTest, ValidateCleanDataset) {
  const TempDir dir;
  const BopFixture fixture(dir.path());
  BopValidateOptions options;
  options.decode_images = true;
  options.check_masks = true;
  options.load_models = true;
  const util::Diagnostics diagnostics = ValidateDataset(dir.path(), {}, options);
  EXPECT_TRUE(diagnostics.empty()) << diagnostics.ToString();
}

TEST(BopTest, ValidateReportsEveryProblem) {
  const TempDir dir;
  BopFixture fixture(dir.path());
  fixture.scene_gt(1)["0"][0]["cam_R_m2c"] = {1, 0, 0};
  fixture.scene_gt(1)["0"][1]["obj_id"] = 42;
  fixture.scene_gt(1)["9"] = nlohmann::json::array();
  fixture.scene_camera(2)["3"]["depth_scale"] = "1";
  fixture.WriteSceneJson(1);
  fixture.WriteSceneJson(2);
  fs::remove(fixture.ScenePath(2) / "gray" / "000000.png");
  fs::remove(fixture.ScenePath(1) / "mask" / "000001_000000.png");
  fs::remove(dir / "models" / "obj_000003.ply");
  fixture.targets().push_back({{"scene_id", 2}, {"im_id", 8}, {"obj_id", 1}, {"inst_count", 1}});
  fixture.targets()[2]["inst_count"] = 3;
  fixture.WriteJson("test_targets_bop19.json", fixture.targets());

  BopValidateOptions options;
  options.check_masks = true;
  const util::Diagnostics diagnostics = ValidateDataset(dir.path(), {}, options);
  const std::string text = diagnostics.ToString();
  const std::string scene1 = fixture.ScenePath(1).string();
  const std::string scene2 = fixture.ScenePath(2).string();
  const std::vector<std::string> expected = {
      scene1 + "/scene_gt.json: error: key \"0\"[0].cam_R_m2c: expected 9 numbers, got 3",
      scene1 + "/scene_gt.json: error: key \"0\"[1].obj_id: unknown object id 42",
      scene1 + "/scene_gt.json: error: key \"9\": image 9 is not in scene_camera.json",
      scene2 + "/scene_camera.json: error: key \"3\".depth_scale: expected a number, got a string",
      scene2 + "/rgb/000000.png: error: image not found",
      scene1 + "/mask/000001_000000.png: error: image not found",
      (dir / "models" / "obj_000003.ply").string() + ": error: model file not found",
      (dir / "test_targets_bop19.json").string() + ": error: key [5]: scene 2 image 8 is not in the split 'test'",
      (dir / "test_targets_bop19.json").string() +
          ": error: key [2].inst_count: 3 instances, but scene_gt.json has 1 of object 2 in that image",
  };
  for (const std::string& line : expected) EXPECT_NE(text.find(line), std::string::npos) << line << "\n" << text;
  EXPECT_EQ(diagnostics.num_errors(), expected.size()) << text;
}

}  // namespace
}  // namespace posevote::io
