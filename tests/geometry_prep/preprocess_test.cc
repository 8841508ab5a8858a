// Pipeline::Preprocess with the geometry steps wired in (fill_holes, normals, pyramid), and the
// preprocess section of the config schema. The pipeline is composed from stub plugins: only
// Preprocess runs.
#include <gtest/gtest.h>

#include <memory>
#include <opencv2/core.hpp>
#include <string>

#include "posevote/config/node.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/diagnostics.h"

namespace posevote::pipeline {
namespace {

struct NoOptions {};

class StubPredictor : public FieldPredictor {
 public:
  explicit StubPredictor(const NoOptions&) {}
  util::Result<FieldPrediction> Predict(const Frame&, const Observation&, const ObjectSet&) const override {
    return FieldPrediction{};
  }
};
class StubVoter : public Voter {
 public:
  explicit StubVoter(const NoOptions&) {}
  util::Result<Keypoints> Vote(const VoteInput&) const override { return Keypoints{}; }
};
class StubSolver : public PoseSolver {
 public:
  explicit StubSolver(const NoOptions&) {}
  util::Result<geometry::Rigid3d> Solve(const Points3d&, const Keypoints&) const override {
    return geometry::Rigid3d{};
  }
};

const plugin::Registry& StubRegistry() {
  static const plugin::Registry* registry = [] {
    auto* r = new plugin::Registry();
    const config::OptionsSchema<NoOptions> none;
    EXPECT_TRUE(r->Add(plugin::MakePluginInfo<StubPredictor, NoOptions>("predictor/stub", "stub", none)).ok());
    EXPECT_TRUE(r->Add(plugin::MakePluginInfo<StubVoter, NoOptions>("voter/stub", "stub", none)).ok());
    EXPECT_TRUE(r->Add(plugin::MakePluginInfo<StubSolver, NoOptions>("solver/stub", "stub", none)).ok());
    return r;
  }();
  return *registry;
}

std::unique_ptr<Pipeline> Compose(const PreprocessOptions& preprocess) {
  PipelineOptions options;
  options.preprocess = preprocess;
  options.predictor.type = "predictor/stub";
  options.voter.type = "voter/stub";
  options.solver.type = "solver/stub";
  for (config::ComponentConfig* c : {&options.predictor, &options.voter, &options.solver}) {
    c->params = config::ConfigNode::Map();
  }
  util::Diagnostics diagnostics;
  auto pipeline = Pipeline::Compose(options, StubRegistry(), diagnostics);
  EXPECT_NE(pipeline, nullptr) << diagnostics.ToString();
  return pipeline;
}

// A block nested in a stage's params that declares a requirement of the preprocess (as
// fusion/ffb6d declares fusion_indices): CheckStages finds it by its plugin's declaration, names
// the block and where it is, and accepts it once the preprocess builds it. (Compose adds the same
// needs to the created stages: tests/ffb6d_pvn3d/network_test.cc, with the real fusion/ffb6d.)
TEST(PreprocessFit, ANestedBlockRequiringFusionIndicesNeedsThemBuilt) {
  plugin::Registry registry;
  const config::OptionsSchema<NoOptions> none;
  ASSERT_TRUE(registry.Add(plugin::MakePluginInfo<StubPredictor, NoOptions>(
      "predictor/nesting", "stub", none, plugin::Capabilities::Of({}, {}))).ok());
  ASSERT_TRUE(registry.Add(plugin::MakePluginInfo<StubVoter, NoOptions>("voter/stub", "stub", none)).ok());
  ASSERT_TRUE(registry.Add(plugin::MakePluginInfo<StubSolver, NoOptions>("solver/stub", "stub", none)).ok());
  ASSERT_TRUE(registry.Add(plugin::MakePluginInfo<StubVoter, NoOptions>(
      "block/needy", "stub", none, plugin::Capabilities::Of({plugin::capability::kFusionIndices}, {}))).ok());
  ASSERT_TRUE(registry.Add(plugin::MakePluginInfo<StubVoter, NoOptions>("block/plain", "stub", none)).ok());

  PipelineOptions options;
  options.predictor.type = "predictor/nesting";
  options.voter.type = "voter/stub";
  options.solver.type = "solver/stub";
  for (config::ComponentConfig* c : {&options.predictor, &options.voter, &options.solver}) {
    c->params = config::ConfigNode::Map();
  }
  config::ConfigNode blocks = config::ConfigNode::Sequence();
  for (const char* type : {"block/plain", "block/needy", "block/needy"}) {
    config::ConfigNode block = config::ConfigNode::Map();
    block.Set("type", config::ConfigNode::Scalar(type));
    blocks.Append(std::move(block));
  }
  options.predictor.params.Set("blocks", std::move(blocks));

  options.preprocess.pyramid.fusion_indices = false;
  util::Diagnostics refused;
  CheckStages(options, registry, refused);
  const std::string text = refused.ToString();
  EXPECT_EQ(refused.num_errors(), 1u) << text;  // one error per missing word, at its first block
  EXPECT_NE(text.find("'predictor/nesting' (predictor) has a block 'block/needy' (predictor.params.blocks[1]), "
                      "which requires 'fusion_indices'"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("set preprocess.pyramid.fusion_indices: true"), std::string::npos) << text;

  options.preprocess.pyramid.fusion_indices = true;
  util::Diagnostics fits;
  CheckStages(options, registry, fits);
  EXPECT_EQ(fits.num_errors(), 0u) << fits.ToString();
}

// A 640×480 frame of a tilted plane at ≈ 1 m with a 20×20 hole and no depth above row 40.
Frame PlaneFrame() {
  Frame frame;
  frame.camera = {572.4114, 573.57043, 325.2611, 242.04899, 640, 480};
  frame.depth = cv::Mat(480, 640, CV_32F);
  for (int v = 0; v < 480; ++v) {
    for (int u = 0; u < 640; ++u) frame.depth.at<float>(v, u) = 0.9f + 0.0004f * v;
  }
  frame.depth.rowRange(0, 40).setTo(0);
  frame.depth(cv::Rect(300, 200, 20, 20)).setTo(0);
  frame.rgb = cv::Mat(480, 640, CV_8UC3, cv::Scalar(10, 20, 30));
  frame.frame_id = "plane";
  return frame;
}

TEST(Preprocess, DefaultsGiveReferenceNormalsAndTheFourLevelPyramid) {
  const auto pipeline = Compose({});
  ASSERT_NE(pipeline, nullptr);
  auto obs = pipeline->Preprocess(PlaneFrame());
  ASSERT_TRUE(obs.ok()) << obs.status().ToString();
  const int n = 12800;
  ASSERT_EQ(obs->points.rows(), n);
  ASSERT_EQ(obs->normals.rows(), n);
  ASSERT_EQ(obs->normal_map.type(), CV_32FC3);
  int facing = 0;
  for (int i = 0; i < n; ++i) {
    const int p = obs->pixel_index[i];
    const cv::Vec3f& m = obs->normal_map.at<cv::Vec3f>(p / 640, p % 640);
    ASSERT_EQ(obs->normals(i, 0), m[0]);
    ASSERT_EQ(obs->normals(i, 1), m[1]);
    ASSERT_EQ(obs->normals(i, 2), m[2]);
    facing += m[2] < -0.9f ? 1 : 0;  // the plane tilts ≈ 13° away from the optical axis
  }
  EXPECT_GT(facing, n * 9 / 10);
  ASSERT_EQ(obs->pyramid.levels.size(), 4u);
  EXPECT_EQ(obs->pyramid.levels[3].num_points, 200);
  EXPECT_EQ(obs->pyramid.levels[3].pool.rows(), 50);
  EXPECT_TRUE(obs->pyramid.fusion.empty());
  // No fill: the hole stays a hole.
  EXPECT_EQ(obs->xyz_map.at<cv::Vec3f>(210, 310)[2], 0.0f);
}

TEST(Preprocess, FillHolesFillsBelowTheTopRowOnly) {
  PreprocessOptions options;
  options.fill_holes = true;
  const auto pipeline = Compose(options);
  ASSERT_NE(pipeline, nullptr);
  auto obs = pipeline->Preprocess(PlaneFrame());
  ASSERT_TRUE(obs.ok()) << obs.status().ToString();
  // The fill takes the nearest depth around the hole: within the hole's 20 rows × 0.4 mm/row.
  EXPECT_NEAR(obs->xyz_map.at<cv::Vec3f>(210, 310)[2], 0.9f + 0.0004f * 210, 1e-2f);
  EXPECT_EQ(obs->xyz_map.at<cv::Vec3f>(20, 310)[2], 0.0f);
  const cv::Vec3f& n = obs->normal_map.at<cv::Vec3f>(210, 310);
  EXPECT_LT(n[2], -0.9f);  // the filled pixels get normals too
}

TEST(Preprocess, NormalsNoneAndPcl) {
  PreprocessOptions none;
  none.normals = pipeline::NormalEstimator::kNone;
  auto obs = Compose(none)->Preprocess(PlaneFrame());
  ASSERT_TRUE(obs.ok()) << obs.status().ToString();
  EXPECT_EQ(obs->normals.rows(), 0);
  EXPECT_TRUE(obs->normal_map.empty());

  PreprocessOptions pcl;
  pcl.normals = pipeline::NormalEstimator::kPcl;
  obs = Compose(pcl)->Preprocess(PlaneFrame());
  ASSERT_TRUE(obs.ok()) << obs.status().ToString();
  ASSERT_EQ(obs->normals.rows(), 12800);
  int facing = 0;
  for (int i = 0; i < 12800; ++i) facing += obs->normals(i, 2) < -0.9f ? 1 : 0;
  EXPECT_GT(facing, 12800 * 9 / 10);
}

TEST(Preprocess, FusionIndicesOnRequestAndPyramidErrors) {
  PreprocessOptions fusion;
  fusion.pyramid.fusion_indices = true;
  auto obs = Compose(fusion)->Preprocess(PlaneFrame());
  ASSERT_TRUE(obs.ok()) << obs.status().ToString();
  ASSERT_EQ(obs->pyramid.fusion.size(), 7u);
  EXPECT_EQ(obs->pyramid.fusion[0].name, "ds0");
  EXPECT_EQ(obs->pyramid.fusion[0].pixel_to_point.size(), 120 * 160);
  EXPECT_EQ(obs->pyramid.fusion[6].name, "up2");
  EXPECT_EQ(obs->pyramid.fusion[6].point_to_pixels.rows(), 3200);

  PreprocessOptions few;
  few.num_points = 500;
  EXPECT_EQ(Compose(few)->Preprocess(PlaneFrame()).status().code(), util::StatusCode::kInvalidArgument);
  few.pyramid.num_levels = 0;
  obs = Compose(few)->Preprocess(PlaneFrame());
  ASSERT_TRUE(obs.ok()) << obs.status().ToString();
  EXPECT_TRUE(obs->pyramid.levels.empty());
}

TEST(PreprocessSchema, ReadsTheNewKeysWithTheirDefaults) {
  util::Diagnostics diagnostics;
  auto root = config::ParseYamlString(
      "preprocess: {fill_holes: true, normals: pcl, pyramid: {levels: 3, fusion_indices: true}}\n", "test.yaml",
      diagnostics);
  ASSERT_TRUE(root.has_value()) << diagnostics.ToString();
  const config::ParamSchema& schema = *PipelineSchema().schema().Find("preprocess")->nested;
  const config::ConfigNode resolved = schema.Resolve(*root->Find("preprocess"), "preprocess", nullptr, diagnostics);
  ASSERT_FALSE(diagnostics.has_errors()) << diagnostics.ToString();
  config::ConfigNode top = config::ConfigNode::Map();
  top.Set("preprocess", resolved);
  const PreprocessOptions read = PipelineSchema().Read(top).preprocess;
  EXPECT_TRUE(read.fill_holes);
  EXPECT_EQ(read.normals, pipeline::NormalEstimator::kPcl);
  EXPECT_EQ(read.num_points, 12800);
  EXPECT_EQ(read.pyramid.num_levels, 3);
  EXPECT_EQ(read.pyramid.num_neighbours, 16);
  EXPECT_TRUE(read.pyramid.fusion_indices);
  EXPECT_EQ(read.pyramid.encoder_strides, (std::vector<int>{4, 8, 8, 8}));

  util::Diagnostics bad;
  auto wrong = config::ParseYamlString("{normals: estimate}\n", "bad.yaml", bad);
  ASSERT_TRUE(wrong.has_value());
  schema.Resolve(*wrong, "preprocess", nullptr, bad);
  EXPECT_TRUE(bad.has_errors());
  EXPECT_NE(bad.ToString().find("preprocess.normals"), std::string::npos) << bad.ToString();
}

}  // namespace
}  // namespace posevote::pipeline
