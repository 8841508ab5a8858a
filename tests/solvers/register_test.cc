// RegisterSolverPlugins into a fresh registry, and creation through the registry.
#include "solvers/register.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "posevote/pipeline/interfaces.h"
#include "solvers/ceres_refiner.h"
#include "solvers/icp_refiner.h"
#include "solvers/kabsch.h"
#include "synthetic.h"

namespace posevote::solvers {
namespace {

bool Contains(const std::vector<std::string>& words, std::string_view word) {
  return std::find(words.begin(), words.end(), word) != words.end();
}

TEST(RegisterSolverPluginsTest, RegistersTheThreeKeys) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterSolverPlugins(registry).ok());
  EXPECT_EQ(registry.Keys(), (std::vector<std::string>{"refiner/ceres", "refiner/icp", "solver/kabsch"}));
  for (const plugin::PluginInfo* info : registry.List()) {
    EXPECT_FALSE(info->description.empty()) << info->key;
    for (const config::ParamSpec& spec : info->schema->specs()) {
      EXPECT_FALSE(spec.help.empty()) << info->key << "." << spec.name;
      EXPECT_FALSE(spec.default_value.is_null()) << info->key << "." << spec.name;
      const bool numeric = spec.type == config::ParamType::kInt || spec.type == config::ParamType::kFloat;
      EXPECT_EQ(numeric, spec.min.has_value()) << info->key << "." << spec.name << " needs a range";
    }
  }
  const auto again = RegisterSolverPlugins(registry);
  EXPECT_EQ(again.code(), util::StatusCode::kAlreadyExists);
}

TEST(RegisterSolverPluginsTest, CreatesFromDefaults) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterSolverPlugins(registry).ok());

  auto solver = registry.Create<pipeline::PoseSolver>("solver/kabsch", KabschSchema().DefaultsNode());
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  EXPECT_EQ((*solver)->key(), "solver/kabsch");
  EXPECT_TRUE(Contains((*solver)->Requires(), plugin::capability::kKeypoints));
  EXPECT_TRUE(Contains((*solver)->Provides(), plugin::capability::kPose));

  Points3d model(4, 3);
  model << 0, 0, 0, 0.1, 0, 0, 0, 0.1, 0, 0, 0, 0.1;
  pipeline::Keypoints keypoints;
  keypoints.positions = model.rowwise() + Eigen::RowVector3d(0.01, 0.02, 0.5);
  const auto pose = (*solver)->Solve(model, keypoints);
  ASSERT_TRUE(pose.ok()) << pose.status().ToString();
  EXPECT_LT((pose->translation - Eigen::Vector3d(0.01, 0.02, 0.5)).norm(), 1e-12);

  for (const char* key : {"refiner/ceres", "refiner/icp"}) {
    const plugin::PluginInfo* info = registry.Find(key);
    ASSERT_NE(info, nullptr);
    config::ConfigNode defaults = config::ConfigNode::Map();
    for (const config::ParamSpec& spec : info->schema->specs()) defaults.Set(spec.name, spec.default_value);
    auto refiner = registry.Create<pipeline::PoseRefiner>(key, defaults);
    ASSERT_TRUE(refiner.ok()) << refiner.status().ToString();
    EXPECT_TRUE(Contains((*refiner)->Provides(), plugin::capability::kPose)) << key;
  }
  EXPECT_FALSE(registry.Create<pipeline::PoseRefiner>("solver/kabsch", KabschSchema().DefaultsNode()).ok());
}

TEST(RegisterSolverPluginsTest, ParamsReachTheOptions) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterSolverPlugins(registry).ok());
  config::ConfigNode params = KabschSchema().DefaultsNode();
  params.Set("weighting", config::ConfigNode::Scalar("spread", {}, /*quoted=*/true));
  auto solver = registry.Create<pipeline::PoseSolver>("solver/kabsch", params);
  ASSERT_TRUE(solver.ok());
  Points3d model(4, 3);
  model << 0, 0, 0, 0.1, 0, 0, 0, 0.1, 0, 0, 0, 0.1;
  pipeline::Keypoints keypoints;
  keypoints.positions = model;
  // Spread weighting without spreads is a precondition failure, which shows the param arrived.
  EXPECT_EQ((*solver)->Solve(model, keypoints).status().code(), util::StatusCode::kFailedPrecondition);

  const KabschOptions read = KabschSchema().Read(params);
  EXPECT_EQ(read.weighting, KabschWeighting::kSpread);
  config::ConfigNode icp = IcpRefinerSchema().DefaultsNode();
  icp.Set("method", config::ConfigNode::Scalar("point_to_plane", {}, true));
  icp.Set("max_iterations", config::ConfigNode::Scalar("40"));
  const IcpRefinerOptions icp_read = IcpRefinerSchema().Read(icp);
  EXPECT_EQ(icp_read.method, IcpMethod::kPointToPlane);
  EXPECT_EQ(icp_read.max_iterations, 40);
  const CeresRefinerOptions ceres_defaults = CeresRefinerSchema().Read(CeresRefinerSchema().DefaultsNode());
  EXPECT_EQ(ceres_defaults.loss, CeresLoss::kHuber);
  EXPECT_DOUBLE_EQ(ceres_defaults.scale_m, 0.005);
  EXPECT_EQ(ceres_defaults.outer_iterations, 3);
  EXPECT_EQ(ceres_defaults.num_threads, 1);
}

// One instance of each plugin serves several threads at once (const methods, no mutable
// state) and, being deterministic, gives each thread exactly the serial result.
TEST(RegisterSolverPluginsTest, InstancesServeConcurrentCalls) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterSolverPlugins(registry).ok());
  std::mt19937 rng(51);
  testing::BoxScene scene = testing::MakeBoxScene(0.005f, 8, /*oblique=*/true, 2000, rng);
  testing::AddNoise(scene.keypoints, 0.002, rng);
  const Points3d& fields = scene.fields;
  const pipeline::Keypoints& keypoints = scene.keypoints;

  auto solver = registry.Create<pipeline::PoseSolver>("solver/kabsch", KabschSchema().DefaultsNode());
  config::ConfigNode ceres_params = CeresRefinerSchema().DefaultsNode();
  ceres_params.Set("point_to_plane", config::ConfigNode::Scalar("true"));
  auto ceres = registry.Create<pipeline::PoseRefiner>("refiner/ceres", ceres_params);
  auto icp = registry.Create<pipeline::PoseRefiner>("refiner/icp", IcpRefinerSchema().DefaultsNode());
  ASSERT_TRUE(solver.ok() && ceres.ok() && icp.ok());

  auto run = [&]() -> std::vector<geometry::Rigid3d> {
    const auto fit = (*solver)->Solve(fields, keypoints);
    if (!fit.ok()) return {};
    std::mt19937 perturb_rng(52);
    pipeline::RefineInput input;
    input.cam_from_obj = testing::Perturb(*fit, 0.02, 0.003, perturb_rng);
    input.model_points = &fields;
    input.keypoints = &keypoints;
    input.votes = &scene.votes;
    input.model = &scene.model;
    const auto by_ceres = (*ceres)->Refine(input);
    const auto by_icp = (*icp)->Refine(input);
    if (!by_ceres.ok() || !by_icp.ok()) return {};
    return {*fit, by_ceres->cam_from_obj, by_icp->cam_from_obj};
  };
  const std::vector<geometry::Rigid3d> serial = run();
  ASSERT_EQ(serial.size(), 3u);
  std::vector<std::vector<geometry::Rigid3d>> concurrent(4);
  std::vector<std::thread> threads;
  for (auto& out : concurrent) threads.emplace_back([&run, &out] { out = run(); });
  for (std::thread& t : threads) t.join();
  for (const auto& out : concurrent) {
    ASSERT_EQ(out.size(), 3u);
    for (std::size_t i = 0; i < 3; ++i) {
      EXPECT_EQ(out[i].rotation, serial[i].rotation) << "result " << i;
      EXPECT_EQ(out[i].translation, serial[i].translation) << "result " << i;
    }
  }
}

}  // namespace
}  // namespace posevote::solvers
