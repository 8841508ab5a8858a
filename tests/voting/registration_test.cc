// RegisterVotingPlugins: keys, schemas, factories, capabilities.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/plugin/plugin.h"
#include "posevote/plugin/registry.h"
#include "voting/meanshift.h"
#include "voting/ransac.h"
#include "voting/register.h"
#include "voting/wvwv.h"

namespace posevote::voting {
namespace {

namespace capability = plugin::capability;

TEST(RegistrationTest, RegistersTheThreeVoters) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterVotingPlugins(registry).ok());
  EXPECT_EQ(registry.Keys("voter"), (std::vector<std::string>{"voter/meanshift", "voter/ransac", "voter/wvwv"}));
  EXPECT_EQ(registry.size(), 3u);
  for (const plugin::PluginInfo* info : registry.List()) {
    EXPECT_FALSE(info->description.empty());
    for (const config::ParamSpec& spec : info->schema->specs()) EXPECT_FALSE(spec.help.empty()) << spec.name;
  }
}

TEST(RegistrationTest, RegisteringTwiceIsADuplicate) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterVotingPlugins(registry).ok());
  EXPECT_EQ(RegisterVotingPlugins(registry).code(), util::StatusCode::kAlreadyExists);
}

TEST(RegistrationTest, CreatesEachVoterFromItsDefaults) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterVotingPlugins(registry).ok());
  auto wvwv = registry.Create<pipeline::Voter>("voter/wvwv", WvwvSchema().DefaultsNode());
  ASSERT_TRUE(wvwv.ok()) << wvwv.status().ToString();
  EXPECT_EQ((*wvwv)->key(), "voter/wvwv");
  EXPECT_EQ((*wvwv)->Requires(), (std::vector<std::string>{std::string(capability::kOffsets)}));
  EXPECT_EQ((*wvwv)->Provides(), (std::vector<std::string>{std::string(capability::kKeypoints),
                                                           std::string(capability::kKeypointCovariance)}));
  auto meanshift = registry.Create<pipeline::Voter>("voter/meanshift", MeanShiftSchema().DefaultsNode());
  ASSERT_TRUE(meanshift.ok());
  EXPECT_EQ((*meanshift)->Requires(),
            (std::vector<std::string>{std::string(capability::kOffsets), std::string(capability::kOffsetMagnitude)}));
  EXPECT_EQ((*meanshift)->Provides(), (std::vector<std::string>{std::string(capability::kKeypoints)}));
  auto ransac = registry.Create<pipeline::Voter>("voter/ransac", RansacSchema().DefaultsNode());
  ASSERT_TRUE(ransac.ok());
  EXPECT_EQ((*ransac)->Requires(), (std::vector<std::string>{std::string(capability::kOffsets)}));
  EXPECT_EQ(registry.Create<pipeline::PoseSolver>("voter/wvwv", WvwvSchema().DefaultsNode()).status().code(),
            util::StatusCode::kInvalidArgument);
}

TEST(RegistrationTest, SchemaDefaultsAreTheOptionDefaults) {
  const WvwvOptions wvwv = WvwvSchema().Read(WvwvSchema().DefaultsNode());
  EXPECT_EQ(wvwv.top_k, 80);
  EXPECT_EQ(wvwv.robust.loss, RobustLoss::kNone);
  EXPECT_EQ(wvwv.robust.scale_m, WvwvOptions{}.robust.scale_m);
  EXPECT_EQ(wvwv.robust.iterations, WvwvOptions{}.robust.iterations);
  const MeanShiftOptions meanshift = MeanShiftSchema().Read(MeanShiftSchema().DefaultsNode());
  EXPECT_EQ(meanshift.variant, MeanShiftVariant::kBlurring);
  EXPECT_EQ(meanshift.bandwidth_m, 0.04);
  EXPECT_EQ(meanshift.max_iterations, 300);
  EXPECT_EQ(meanshift.threads, 0);
  const RansacOptions ransac = RansacSchema().Read(RansacSchema().DefaultsNode());
  EXPECT_EQ(ransac.hypotheses, 128);
  EXPECT_EQ(ransac.inlier_cos, 0.99);
  EXPECT_EQ(ransac.confidence, 0.99);
  EXPECT_EQ(ransac.max_rounds, 20);
}

TEST(RegistrationTest, SchemasDescribeNamesTypesAndUnits) {
  const auto wvwv_schema = WvwvSchema();
  const auto meanshift_schema = MeanShiftSchema();
  const auto ransac_schema = RansacSchema();
  const config::ParamSchema& wvwv = wvwv_schema.schema();
  EXPECT_EQ(wvwv.Names(), (std::vector<std::string>{"top_k", "robust"}));
  const config::ParamSpec* robust = wvwv.Find("robust");
  ASSERT_NE(robust, nullptr);
  EXPECT_EQ(robust->type, config::ParamType::kMap);
  ASSERT_NE(robust->nested, nullptr);
  EXPECT_EQ(robust->nested->Names(), (std::vector<std::string>{"loss", "scale_m", "iterations"}));
  EXPECT_EQ(robust->nested->Find("loss")->type, config::ParamType::kEnum);
  EXPECT_EQ(robust->nested->Find("loss")->choices, (std::vector<std::string>{"none", "huber", "cauchy"}));
  EXPECT_EQ(robust->nested->Find("scale_m")->unit, "m");
  const config::ParamSchema& meanshift = meanshift_schema.schema();
  EXPECT_EQ(meanshift.Names(), (std::vector<std::string>{"variant", "bandwidth_m", "max_iterations", "threads"}));
  EXPECT_EQ(meanshift.Find("bandwidth_m")->unit, "m");
  EXPECT_EQ(meanshift.Find("variant")->choices, (std::vector<std::string>{"blurring", "classic"}));
  const config::ParamSchema& ransac = ransac_schema.schema();
  EXPECT_EQ(ransac.Names(), (std::vector<std::string>{"hypotheses", "inlier_cos", "confidence", "max_rounds", "seed"}));
}

// A resolved params map with values other than the defaults reaches the Options.
TEST(RegistrationTest, ParamsReachTheOptions) {
  config::ConfigNode params = WvwvSchema().DefaultsNode();
  params.Set("top_k", config::ConfigNode::Scalar("0"));
  params.FindMutable("robust")->Set("loss", config::ConfigNode::Scalar("cauchy", {}, /*quoted=*/true));
  params.FindMutable("robust")->Set("scale_m", config::ConfigNode::Scalar("0.02"));
  const WvwvOptions options = WvwvSchema().Read(params);
  EXPECT_EQ(options.top_k, 0);
  EXPECT_EQ(options.robust.loss, RobustLoss::kCauchy);
  EXPECT_EQ(options.robust.scale_m, 0.02);
  plugin::Registry registry;
  ASSERT_TRUE(RegisterVotingPlugins(registry).ok());
  auto voter = registry.Create<pipeline::Voter>("voter/wvwv", params);
  ASSERT_TRUE(voter.ok());
  EXPECT_EQ(dynamic_cast<const WvwvVoter&>(**voter).options().robust.loss, RobustLoss::kCauchy);
}

// Bad options are refused when the voter is made, through the registry with the message Resolve
// gives for the same file, and through Create for a struct built in code, with the same words.
TEST(RegistrationTest, BadOptionsAreRefusedWhenTheVoterIsMade) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterVotingPlugins(registry).ok());
  util::Diagnostics d;
  const auto params = config::ParseYamlString("top_k: 10\nrobust: {loss: cauchy, scale_m: -0.5}\n", "wvwv.yaml", d);
  ASSERT_TRUE(params.has_value()) << d.ToString();
  WvwvSchema().schema().Resolve(*params, "voter.params", &registry, d);
  const std::string message = "robust.scale_m: -0.5 m is out of range: expected a value >= 1e-09 m";
  EXPECT_EQ(d.ToString(), "wvwv.yaml:2:33: error: voter.params." + message + "\n");
  auto voter = registry.Create<pipeline::Voter>("voter/wvwv", *params, "voter.params");
  ASSERT_FALSE(voter.ok());
  EXPECT_EQ(voter.status().message(), "creating 'voter/wvwv': wvwv.yaml:2:33: error: voter.params." + message);
  WvwvOptions options;
  options.robust.loss = RobustLoss::kCauchy;
  options.robust.scale_m = -0.5;
  EXPECT_EQ(WvwvVoter::Create(options).status().message(), "voter/wvwv." + message);
}

}  // namespace
}  // namespace posevote::voting
