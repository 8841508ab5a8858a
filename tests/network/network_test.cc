// nn::Network (composition, stage loop, checkpoints, reference import) and predictor/learned,
// on the real backbone/fusion/head/learned plugin libraries of the build tree (through the real
// loader), with the shipped configs and seeded synthetic frames.
#include <torch/torch.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <set>

#include "posevote/nn/input.h"
#include "posevote/nn/loss.h"
#include "posevote/nn/targets.h"
#include "posevote/nn/network.h"
#include "posevote/pipeline/config.h"
#include "posevote/nn/runtime.h"
#include "posevote/nn/sync_batch_norm.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/synth/scene.h"
#include "posevote/plugin/loader.h"
#include "network_test_util.h"

namespace posevote {
namespace {

using nn::Network;
using nn::NetworkConfig;

using nn_test::GetPlugins;
using nn_test::LoadConfig;
using nn_test::MakeNet;
using nn_test::MakeSample;
using nn_test::NetConfig;
using nn_test::Sample;
using nn_test::SameTensors;

// Built once (the first caller reports a failure; later callers see ok == false).
const Sample& TinySample() {
  static const Sample* s = [] {
    auto* sample = new Sample();
    MakeSample("dftr-tiny.yaml", 3, *sample);
    return sample;
  }();
  return *s;
}
constexpr const char* kNoSample = "the tiny synthetic sample could not be built (see the first failure)";

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("posevote_network_test_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

// ---- composition ---------------------------------------------------------------------------

TEST(NetworkComposition, TinyStagesHaveTheReferenceLayout) {
  const NetworkConfig c = NetConfig("dftr-tiny.yaml");
  auto net = MakeNet(c);
  ASSERT_NE(net, nullptr);
  std::vector<std::string> names;
  for (const auto& s : net->stages()) names.push_back(s.stage);
  EXPECT_EQ(names, (std::vector<std::string>{"ds0", "ds1", "ds2", "ds3", "up0", "up1", "up2", "up3"}));
  // Strides of docs/references.md §1.2 (image) and ratio-4 levels (points).
  const std::vector<int> stride = {4, 8, 8, 8, 4, 2, 2, 1};
  const int n = c.num_points;
  const std::vector<int> points = {n / 4, n / 16, n / 64, n / 256, n / 64, n / 16, n / 4, n};
  for (std::size_t i = 0; i < names.size(); ++i) {
    EXPECT_EQ(net->stages()[i].rgb.image_height, c.image_height / stride[i]) << names[i];
    EXPECT_EQ(net->stages()[i].rgb.image_width, c.image_width / stride[i]) << names[i];
    EXPECT_EQ(net->stages()[i].point.num_points, points[i]) << names[i];
  }
  EXPECT_EQ(net->stages()[3].fusion_key, "fusion/dftr");
  EXPECT_EQ(net->stages()[4].fusion_key, "fusion/dftr");
  // fp32 weights within 20 MB.
  EXPECT_LE(net->num_parameters() * 4, 20'000'000);
}

// train.sync_batchnorm reaches every BatchNorm of the network (backbones, fusion, head).
TEST(NetworkComposition, EveryBatchNormOfTheTinyNetworkCanSynchronise) {
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"));
  ASSERT_NE(net, nullptr);
  const nn::BatchNormLayers found = nn::FindBatchNormLayers(*net->module());
  EXPECT_TRUE(found.plain.empty()) << found.plain.front();
  EXPECT_GT(found.synchronisable, 50);
  std::printf("dftr-tiny: %d BatchNorm layers, all synchronisable\n", found.synchronisable);
}

TEST(NetworkComposition, FullConfigMatchesThePaperSizes) {
  auto net = MakeNet(NetConfig("dftr.yaml"));
  ASSERT_NE(net, nullptr);
  // docs/references.md §1.2–1.3: ds3 RGB 1024@60×80 and points 512@50; up0 RGB 256@120×160, points 256@200;
  // up3 64@480×640 and 64@12800.
  const auto& st = net->stages();
  ASSERT_EQ(st.size(), 8u);
  EXPECT_EQ(st[3].rgb.image_channels, 1024);
  EXPECT_EQ(st[3].rgb.image_height * st[3].rgb.image_width, 60 * 80);
  EXPECT_EQ(st[3].point.point_channels, 512);
  EXPECT_EQ(st[3].point.num_points, 50);
  EXPECT_EQ(st[4].rgb.image_channels, 256);
  EXPECT_EQ(st[4].rgb.image_height * st[4].rgb.image_width, 120 * 160);
  EXPECT_EQ(st[4].point.point_channels, 256);
  EXPECT_EQ(st[4].point.num_points, 200);
  EXPECT_EQ(st[7].rgb.image_channels, 64);
  EXPECT_EQ(st[7].rgb.image_height, 480);
  EXPECT_EQ(st[7].point.point_channels, 64);
  EXPECT_EQ(st[7].point.num_points, 12800);
  // The DFTr blocks' positional embeddings: 1×4850×2048 and 1×19400×512 (docs/references.md §1.3).
  const auto tensors = net->NamedTensors();
  ASSERT_TRUE(tensors.count("fusion.ds3.dftr.pos_emb"));
  EXPECT_EQ(tensors.at("fusion.ds3.dftr.pos_emb").sizes(), (c10::IntArrayRef{1, 4850, 2048}));
  ASSERT_TRUE(tensors.count("fusion.up0.dftr.pos_emb"));
  EXPECT_EQ(tensors.at("fusion.up0.dftr.pos_emb").sizes(), (c10::IntArrayRef{1, 19400, 512}));
}

TEST(NetworkComposition, FusionAtAStageOneBackboneLacksNamesBoth) {
  NetworkConfig c = NetConfig("dftr-tiny.yaml");
  ASSERT_EQ(c.fusion.size(), 2u);
  c.fusion[0].extra.Set("at", config::ConfigNode::Scalar("up9"));
  auto net = Network::Create(c, GetPlugins().registry);
  ASSERT_FALSE(net.ok());
  const std::string m = net.status().message();
  EXPECT_NE(m.find("fusion[0]"), std::string::npos) << m;
  EXPECT_NE(m.find("up9"), std::string::npos) << m;
  EXPECT_NE(m.find("rgb_backbone"), std::string::npos) << m;
  EXPECT_NE(m.find("point_backbone"), std::string::npos) << m;
}

TEST(NetworkComposition, TwoBlocksAtOneStageAreRefused) {
  NetworkConfig c = NetConfig("dftr-tiny.yaml");
  ASSERT_EQ(c.fusion.size(), 2u);
  c.fusion[1].extra.Set("at", config::ConfigNode::Scalar("ds3"));
  auto net = Network::Create(c, GetPlugins().registry);
  ASSERT_FALSE(net.ok());
  EXPECT_NE(net.status().message().find("already has a fusion block"), std::string::npos) << net.status().message();
}

TEST(NetworkComposition, ABlockWithBadOptionsIsRefusedWhenMadeNamingTheBlock) {
  // dim not divisible by heads: fusion/dftr's schema rule refuses the block when the registry
  // makes it, before any stage is bound; the message names the block and the rule.
  NetworkConfig c = NetConfig("dftr-tiny.yaml");
  ASSERT_EQ(c.fusion.size(), 2u);
  c.fusion[1].params.Set("heads", config::ConfigNode::Scalar("3"));
  auto net = Network::Create(c, GetPlugins().registry);
  ASSERT_FALSE(net.ok());
  const std::string m = net.status().message();
  EXPECT_NE(m.find("fusion[1]"), std::string::npos) << m;
  EXPECT_NE(m.find("fusion/dftr.heads: heads (3) must divide dim (64)"), std::string::npos) << m;
}

TEST(NetworkComposition, SwappedBackbonesAreRefused) {
  NetworkConfig c = NetConfig("dftr-tiny.yaml");
  std::swap(c.rgb_backbone, c.point_backbone);
  auto net = Network::Create(c, GetPlugins().registry);
  ASSERT_FALSE(net.ok());
  EXPECT_NE(net.status().message().find("rgb_backbone (backbone/randla) is a point backbone"), std::string::npos)
      << net.status().message();
}

TEST(NetworkComposition, UnknownComponentIsNotFound) {
  NetworkConfig c = NetConfig("dftr-tiny.yaml");
  c.head.type = "head/nope";
  auto net = Network::Create(c, GetPlugins().registry);
  ASSERT_FALSE(net.ok());
  EXPECT_EQ(net.status().code(), util::StatusCode::kNotFound);
  EXPECT_NE(net.status().message().find("head"), std::string::npos);
}

// ---- forward -------------------------------------------------------------------------------

TEST(NetworkForward, TinyOutputsHaveTheHeadShapes) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  const NetworkConfig c = NetConfig("dftr-tiny.yaml");
  auto net = MakeNet(c);
  ASSERT_NE(net, nullptr);
  net->eval();
  std::vector<std::string> timed;
  net->set_timing_hook([&](const std::string& stage, double ms) {
    timed.push_back(stage);
    EXPECT_GE(ms, 0.0);
  });
  at::NoGradGuard no_grad;
  const auto out = net->Forward(TinySample().input).value();
  const int n = c.num_points, k = net->num_keypoints();
  EXPECT_EQ(out.seg_logits.sizes(), (c10::IntArrayRef{1, c.num_classes, n}));
  EXPECT_EQ(out.offsets.sizes(), (c10::IntArrayRef{1, k + 1, n, 3}));
  EXPECT_EQ(out.confidences.sizes(), (c10::IntArrayRef{1, k + 1, n}));
  EXPECT_TRUE(torch::isfinite(out.seg_logits).all().item<bool>());
  EXPECT_TRUE(torch::isfinite(out.offsets).all().item<bool>());
  // Sigmoid outputs. In eval mode an untrained network's batch norms hold their initial
  // statistics (mean 0, variance 1) and normalise nothing, so the logits are large and many
  // confidences round to exactly 0 or 1 in float; a training-mode forward keeps them inside.
  EXPECT_GE(out.confidences.min().item<float>(), 0.0f);
  EXPECT_LE(out.confidences.max().item<float>(), 1.0f);
  EXPECT_EQ(timed, (std::vector<std::string>{"begin", "ds0", "ds1", "ds2", "ds3", "up0", "up1", "up2", "up3",
                                             "final_fusion", "head"}));
}

// The shipped checkpoint through the inference paths (InferenceMode: the head's fused GEMMs with
// BN folded) against the plain eval forward with autograd on (the head's per-branch path): the
// speed-ups change float rounding only. Tolerance: 1e-5 of each output's largest magnitude.
TEST(NetworkForward, ShippedCheckpointGivesTheSameOutputsOnTheInferencePath) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"));
  ASSERT_NE(net, nullptr);
  const util::Status loaded = net->Load(std::string(POSEVOTE_SOURCE_DIR) + "/models/dftr-synth-tiny.pt");
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  net->eval();
  const auto plain = net->Forward(TinySample().input).value();  // grad mode on
  nn::VectorFieldHead::Output fast;
  {
    c10::InferenceMode inference;
    fast = net->Forward(TinySample().input).value();
  }
  const auto close = [](const at::Tensor& a, const at::Tensor& b) {
    const double scale = std::max(1.0, b.abs().max().item<double>());
    return (a - b).abs().max().item<double>() / scale;
  };
  EXPECT_LT(close(fast.seg_logits, plain.seg_logits.detach()), 1e-5);
  EXPECT_LT(close(fast.offsets, plain.offsets.detach()), 1e-5);
  EXPECT_LT(close(fast.confidences, plain.confidences.detach()), 1e-5);
}

TEST(NetworkForward, SameSeedGivesIdenticalWeightsAndOutputs) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  const NetworkConfig c = NetConfig("dftr-tiny.yaml");
  auto a = MakeNet(c, 7), b = MakeNet(c, 7), other = MakeNet(c, 8);
  ASSERT_TRUE(a && b && other);
  EXPECT_TRUE(SameTensors(a->NamedTensors(), b->NamedTensors()));
  EXPECT_FALSE(SameTensors(a->NamedTensors(), other->NamedTensors()));
  a->eval();
  b->eval();
  at::NoGradGuard no_grad;
  const auto oa = a->Forward(TinySample().input).value(), ob = b->Forward(TinySample().input).value();
  EXPECT_TRUE(at::equal(oa.seg_logits, ob.seg_logits));
  EXPECT_TRUE(at::equal(oa.offsets, ob.offsets));
  EXPECT_TRUE(at::equal(oa.confidences, ob.confidences));
}

TEST(NetworkForward, GradientsReachEveryParameter) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"), 1);
  ASSERT_NE(net, nullptr);
  net->train();
  torch::manual_seed(5);
  const auto out = net->Forward(TinySample().input).value();
  // With batch statistics the sigmoid confidences stay strictly inside (0, 1), so the −log c
  // term of the training loss is finite from the first step.
  EXPECT_GT(out.confidences.min().item<float>(), 0.0f);
  EXPECT_LT(out.confidences.max().item<float>(), 1.0f);
  // A random linear functional of every output, so that no gradient cancels by symmetry.
  const at::Tensor loss = (out.seg_logits * torch::randn_like(out.seg_logits)).sum() +
                          (out.offsets * torch::randn_like(out.offsets)).sum() +
                          (out.confidences * torch::randn_like(out.confidences)).sum();
  loss.backward();
  int checked = 0;
  for (const auto& p : net->module()->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key() << " has no gradient";
    EXPECT_GT(p.value().grad().abs().max().item<float>(), 0.0f) << p.key() << " has an all-zero gradient";
    ++checked;
  }
  EXPECT_GT(checked, 50);
}

// Point order: the head's output at point i must belong to input point i (the cloud's column i,
// the sampled point the targets and the voter use). For the shipped (trained) DFTr-tiny the
// gradient of point i's outputs with respect to the input cloud is largest at point i itself (its
// own features reach the head through RandLA's skip connections; other points only through
// neighbourhoods, pooling and attention). A decoder that put level-0 features back in another
// order fails this. (An untrained network in eval mode does not have the property: with its
// initial batch-norm statistics a few points with extreme features win every max pooling.) The
// bar is a majority of the 16 points checked: by chance the argmax over 2 048 points would be the
// point itself about 16/2048 times in all, a misaligned decoder about never; the shipped models
// have given 13/16 (epoch 16) and 12/16 (epoch 18).
TEST(NetworkForward, EachPointsOutputsDependMostOnItsOwnInputPoint) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"), 2);
  ASSERT_NE(net, nullptr);
  const util::Status loaded = net->Load(std::string(POSEVOTE_SOURCE_DIR) + "/models/dftr-synth-tiny.pt");
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  net->eval();
  nn::NetworkInput input = TinySample().input;
  input.cloud = input.cloud.clone().set_requires_grad(true);
  const auto out = net->Forward(input).value();
  const std::int64_t n = input.cloud.size(2);
  int checked = 0, own = 0;
  for (std::int64_t i = 3; i < n; i += n / 16, ++checked) {
    const at::Tensor g = torch::autograd::grad({out.offsets.select(2, i).sum() + out.seg_logits.select(2, i).sum()},
                                               {input.cloud}, {}, /*retain_graph=*/true)[0];
    const std::int64_t strongest = g[0].abs().sum(0).argmax().item<std::int64_t>();
    own += strongest == i;
  }
  EXPECT_GE(checked, 16);
  EXPECT_GT(own, checked / 2) << "points whose outputs depend most on their own input, of " << checked;
}

// ---- checkpoints ---------------------------------------------------------------------------

TEST(NetworkCheckpoint, SaveLoadRoundTripsExactly) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  const NetworkConfig c = NetConfig("dftr-tiny.yaml");
  auto a = MakeNet(c, 1), b = MakeNet(c, 2);
  ASSERT_TRUE(a && b);
  // Move the batch-norm statistics away from their initial values, so that buffers are covered.
  a->train();
  { at::NoGradGuard no_grad; a->Forward(TinySample().input).value(); }
  const std::string path = TempPath("roundtrip.pt");
  ASSERT_TRUE(a->Save(path).ok());
  EXPECT_FALSE(SameTensors(a->NamedTensors(), b->NamedTensors()));
  const util::Status loaded = b->Load(path);
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  EXPECT_TRUE(SameTensors(a->NamedTensors(), b->NamedTensors()));
  a->eval();
  b->eval();
  at::NoGradGuard no_grad;
  EXPECT_TRUE(
      at::equal(a->Forward(TinySample().input).value().offsets, b->Forward(TinySample().input).value().offsets));
  std::filesystem::remove(path);
}

TEST(NetworkCheckpoint, CheckpointOfAnotherConfigIsRefusedNamingThePart) {
  auto a = MakeNet(NetConfig("dftr-tiny.yaml"));
  auto b = MakeNet(NetConfig("dftr-tiny.yaml", {"predictor.params.num_classes=6"}));
  ASSERT_TRUE(a && b);
  const std::string path = TempPath("other.pt");
  ASSERT_TRUE(a->Save(path).ok());
  const util::Status s = b->Load(path);
  EXPECT_EQ(s.code(), util::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("num_classes"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(path), std::string::npos) << s.message();
  std::filesystem::remove(path);
}

TEST(NetworkCheckpoint, GarbageTruncatedAndMissingFilesAreErrorsNamingTheFile) {
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"));
  ASSERT_NE(net, nullptr);
  const std::string good = TempPath("good.pt");
  ASSERT_TRUE(net->Save(good).ok());
  std::ifstream in(good, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto write = [](const std::string& path, const std::string& content) {
    std::ofstream out(path, std::ios::binary);
    out << content;
  };
  const std::string truncated = TempPath("truncated.pt"), garbage = TempPath("garbage.pt"),
                    empty = TempPath("empty.pt"), corrupt = TempPath("corrupt.pt");
  write(truncated, bytes.substr(0, bytes.size() / 2));
  write(garbage, "this is not a checkpoint at all, just some text\n");
  write(empty, "");
  std::string flipped = bytes;  // a zip whose data area is damaged
  for (std::size_t i = 64; i < flipped.size() / 2; i += 7) flipped[i] = static_cast<char>(~flipped[i]);
  write(corrupt, flipped);
  for (const std::string& path : {truncated, garbage, empty, corrupt}) {
    const util::Status s = net->Load(path);
    EXPECT_FALSE(s.ok()) << path;
    EXPECT_NE(s.message().find(path), std::string::npos) << s.message();
    std::filesystem::remove(path);
  }
  const util::Status missing = net->Load(TempPath("does_not_exist.pt"));
  EXPECT_EQ(missing.code(), util::StatusCode::kNotFound);
  std::filesystem::remove(good);
}

// ---- reference import ----------------------------------------------------------------------

TEST(ReferenceNames, SpotChecksAgainstTheReferenceLayout) {
  // Names from FFB6D/DFTr's ffb6d_linemod.py, pspnet.py, RandLANet.py, pytorch_utils.py.
  EXPECT_EQ(nn::ReferenceNameMap("cnn_pre_stages.0.weight"), "rgb_backbone.feats.conv1.weight");
  EXPECT_EQ(nn::ReferenceNameMap("cnn_pre_stages.1.running_var"), "rgb_backbone.feats.bn1.running_var");
  EXPECT_EQ(nn::ReferenceNameMap("cnn_ds_stages.2.1.2.conv2.weight"), "rgb_backbone.feats.layer4.2.conv2.weight");
  EXPECT_EQ(nn::ReferenceNameMap("cnn_ds_stages.3.0.bottleneck.bias"), "rgb_backbone.psp.bottleneck.bias");
  EXPECT_EQ(nn::ReferenceNameMap("cnn_up_stages.3.1.0.weight"), "rgb_backbone.final.0.weight");
  EXPECT_EQ(nn::ReferenceNameMap("cnn_up_stages.2.0.0.weight"), "rgb_backbone.final.0.weight");
  EXPECT_EQ(nn::ReferenceNameMap("cnn.model.feats.layer1.0.conv1.weight"), "rgb_backbone.feats.layer1.0.conv1.weight");
  EXPECT_EQ(nn::ReferenceNameMap("rndla_ds_stages.1.lfa.att_pooling_1.fc.weight"),
            "point_backbone.dilated_res_blocks.1.lfa.att_pooling_1.fc.weight");
  EXPECT_EQ(nn::ReferenceNameMap("ds_fuse_r2p_pre_layers.0.bn.bn.running_mean"), "fusion.ds3.rgb_pre.bn.running_mean");
  EXPECT_EQ(nn::ReferenceNameMap("up_fuse_p2r_fuse_layers.0.conv.weight"), "fusion.up0.point_post.conv.weight");
  EXPECT_EQ(nn::ReferenceNameMap("ds_dftr_layer.0.pos_emb"), "fusion.ds3.dftr.pos_emb");
  EXPECT_EQ(nn::ReferenceNameMap("up_dftr_layer.0.trans_blocks.0.sa.que_proj.weight"),
            "fusion.up0.dftr.trans_blocks.0.sa.que_proj.weight");
  EXPECT_EQ(nn::ReferenceNameMap("final_fusion_layer.conv4.bias"), "final_fusion.conv4.bias");
  EXPECT_EQ(nn::ReferenceNameMap("rgbd_seg_layer.0.conv.weight"), "head.rgbd_seg_layer.0.weight");
  EXPECT_EQ(nn::ReferenceNameMap("kp_ofst_score_layer.2.bn.bn.running_mean"), "head.kp_ofst_score_layer.7.running_mean");
  EXPECT_EQ(nn::ReferenceNameMap("ctr_ofst_layer.3.conv.bias"), "head.ctr_ofst_layer.9.bias");
  EXPECT_EQ(nn::ReferenceNameMap("optimizer.lr"), "");
  EXPECT_EQ(nn::ReferenceNameMap("cnn_ds_stages.9.weight"), "");
}

// Our name → the reference name, written out independently of ReferenceNameMap (longest prefix
// first): the inverse of the table in docs/network.md.
std::string ToReferenceName(const std::string& ours) {
  static const std::vector<std::pair<std::string, std::string>> inverse = {
      {"rgb_backbone.feats.conv1.", "cnn_pre_stages.0."},
      {"rgb_backbone.feats.bn1.", "cnn_pre_stages.1."},
      {"rgb_backbone.feats.layer1.", "cnn_ds_stages.0."},
      {"rgb_backbone.feats.layer2.", "cnn_ds_stages.1."},
      {"rgb_backbone.feats.layer3.", "cnn_ds_stages.2.0."},
      {"rgb_backbone.feats.layer4.", "cnn_ds_stages.2.1."},
      {"rgb_backbone.psp.", "cnn_ds_stages.3.0."},
      {"rgb_backbone.up_1.", "cnn_up_stages.0.0."},
      {"rgb_backbone.up_2.", "cnn_up_stages.1.0."},
      {"rgb_backbone.final.", "cnn_up_stages.2.0."},
      {"rgb_backbone.up_3.", "cnn_up_stages.3.0."},
      {"point_backbone.fc0.", "rndla_pre_stages."},
      {"point_backbone.dilated_res_blocks.", "rndla_ds_stages."},
      {"point_backbone.decoder_blocks.", "rndla_up_stages."},
      {"fusion.ds3.rgb_pre.bn.", "ds_fuse_r2p_pre_layers.0.bn.bn."},
      {"fusion.ds3.rgb_pre.", "ds_fuse_r2p_pre_layers.0."},
      {"fusion.ds3.point_pre.bn.", "ds_fuse_p2r_pre_layers.0.bn.bn."},
      {"fusion.ds3.point_pre.", "ds_fuse_p2r_pre_layers.0."},
      {"fusion.ds3.rgb_post.bn.", "ds_fuse_r2p_fuse_layers.0.bn.bn."},
      {"fusion.ds3.rgb_post.", "ds_fuse_r2p_fuse_layers.0."},
      {"fusion.ds3.point_post.bn.", "ds_fuse_p2r_fuse_layers.0.bn.bn."},
      {"fusion.ds3.point_post.", "ds_fuse_p2r_fuse_layers.0."},
      {"fusion.ds3.dftr.", "ds_dftr_layer.0."},
      {"fusion.up0.rgb_pre.bn.", "up_fuse_r2p_pre_layers.0.bn.bn."},
      {"fusion.up0.rgb_pre.", "up_fuse_r2p_pre_layers.0."},
      {"fusion.up0.point_pre.bn.", "up_fuse_p2r_pre_layers.0.bn.bn."},
      {"fusion.up0.point_pre.", "up_fuse_p2r_pre_layers.0."},
      {"fusion.up0.rgb_post.bn.", "up_fuse_r2p_fuse_layers.0.bn.bn."},
      {"fusion.up0.rgb_post.", "up_fuse_r2p_fuse_layers.0."},
      {"fusion.up0.point_post.bn.", "up_fuse_p2r_fuse_layers.0.bn.bn."},
      {"fusion.up0.point_post.", "up_fuse_p2r_fuse_layers.0."},
      {"fusion.up0.dftr.", "up_dftr_layer.0."},
      {"final_fusion.", "final_fusion_layer."},
  };
  for (const auto& [from, to] : inverse) {
    if (ours.starts_with(from)) return to + ours.substr(from.size());
  }
  // Heads: head.<layer>.<j>.x with j = 3i (conv) or 3i + 1 (batch norm) ← <layer>.i.conv.x / .i.bn.bn.x
  if (ours.starts_with("head.")) {
    const std::string rest = ours.substr(5);
    const std::size_t a = rest.find('.'), b = rest.find('.', a + 1);
    const int j = std::stoi(rest.substr(a + 1, b - a - 1));
    return rest.substr(0, a) + "." + std::to_string(j / 3) + (j % 3 == 0 ? ".conv" : ".bn.bn") + rest.substr(b);
  }
  return "";
}

// A reference-named state dict with random values for every tensor of `net` (the shared
// `final` module is written under both of its reference names, as torch's state_dict does).
c10::Dict<std::string, at::Tensor> ReferenceStateDict(const Network& net, std::map<std::string, at::Tensor>& values) {
  c10::Dict<std::string, at::Tensor> dict;
  torch::manual_seed(11);
  for (const auto& [name, t] : net.NamedTensors()) {
    const std::string ref = ToReferenceName(name);
    EXPECT_FALSE(ref.empty()) << "no reference name for " << name;
    const at::Tensor v = t.is_floating_point() ? torch::randn(t.sizes(), t.options())
                                               : torch::randint(0, 100, t.sizes(), t.options());
    values[name] = v;
    dict.insert("module." + ref, v);  // as saved from a DataParallel model
    if (ref.starts_with("cnn_up_stages.2.0.")) dict.insert("module.cnn_up_stages.3.1." + ref.substr(18), v);
  }
  return dict;
}

void WriteDict(const std::string& path, const c10::Dict<std::string, at::Tensor>& dict) {
  const std::vector<char> bytes = torch::pickle_save(c10::IValue(dict));
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

TEST(ReferenceImport, EveryTensorOfTheTinyNetworkRoundTripsThroughReferenceNames) {
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"));
  ASSERT_NE(net, nullptr);
  for (const auto& [name, t] : net->NamedTensors()) {
    const std::string ref = ToReferenceName(name);
    EXPECT_EQ(nn::ReferenceNameMap(ref), name) << ref;
  }
  std::map<std::string, at::Tensor> values;
  const std::string path = TempPath("reference.pth");
  WriteDict(path, ReferenceStateDict(*net, values));
  auto report = net->ImportReferenceStateDict(path);
  ASSERT_TRUE(report.ok()) << report.status().message();
  EXPECT_TRUE(report->complete()) << report->Summary();
  EXPECT_EQ(report->loaded.size(), values.size());
  const auto after = net->NamedTensors();
  for (const auto& [name, v] : values) EXPECT_TRUE(at::equal(after.at(name), v)) << name;
  std::filesystem::remove(path);
}

TEST(ReferenceImport, MissingUnexpectedAndMismatchedTensorsAreReportedByName) {
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"));
  ASSERT_NE(net, nullptr);
  std::map<std::string, at::Tensor> values;
  c10::Dict<std::string, at::Tensor> dict = ReferenceStateDict(*net, values);
  EXPECT_EQ(dict.erase("module.ds_dftr_layer.0.pos_emb"), 1u);                                // missing
  dict.insert("module.some_extra_layer.weight", torch::zeros({3}));              // unexpected
  dict.insert_or_assign("module.final_fusion_layer.conv4.bias", torch::zeros({7}));  // wrong shape
  const std::string path = TempPath("reference_bad.pth");
  WriteDict(path, dict);
  const auto before = net->NamedTensors();
  std::map<std::string, at::Tensor> snapshot;
  for (const auto& [name, t] : before) snapshot[name] = t.clone();
  auto strict = net->ImportReferenceStateDict(path);
  ASSERT_FALSE(strict.ok());
  const std::string m = strict.status().message();
  EXPECT_NE(m.find("fusion.ds3.dftr.pos_emb"), std::string::npos) << m;
  EXPECT_NE(m.find("some_extra_layer.weight"), std::string::npos) << m;
  EXPECT_NE(m.find("final_fusion_layer.conv4.bias"), std::string::npos) << m;
  EXPECT_NE(m.find(path), std::string::npos) << m;
  EXPECT_TRUE(SameTensors(net->NamedTensors(), snapshot)) << "a refused import changed the weights";
  auto partial = net->ImportReferenceStateDict(path, /*allow_partial=*/true);
  ASSERT_TRUE(partial.ok()) << partial.status().message();
  // Sorted by name; the mismatched tensor is also missing (nothing of the right shape reached it).
  EXPECT_EQ(partial->missing, (std::vector<std::string>{"final_fusion.conv4.bias", "fusion.ds3.dftr.pos_emb"}));
  EXPECT_EQ(partial->unexpected, (std::vector<std::string>{"module.some_extra_layer.weight"}));
  ASSERT_EQ(partial->mismatched.size(), 1u);
  EXPECT_NE(partial->mismatched[0].find("[7] vs ours"), std::string::npos) << partial->mismatched[0];
  std::filesystem::remove(path);
}

// ---- predictor/learned -----------------------------------------------------------------------

TEST(LearnedPredictor, ProducesAValidFieldPredictionThroughTheRealLoader) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  // Random initialisation (seed 0), not the shipped weights: compared with MakeNet(c, 0) below.
  const pipeline::LoadedConfig loaded = LoadConfig("dftr-tiny.yaml", {"predictor.params.weights=\"\""});
  util::Diagnostics diagnostics;
  auto composed = pipeline::Pipeline::Compose(loaded.options, GetPlugins().registry, diagnostics);
  ASSERT_NE(composed, nullptr) << diagnostics.ToString();
  ASSERT_NE(GetPlugins().registry.Find("predictor/learned"), nullptr);
  EXPECT_NE(GetPlugins().registry.Find("predictor/learned")->library.find("libposevote_learned.so"), std::string::npos);
  const Sample& s = TinySample();
  auto prediction = composed->predictor().Predict(s.frame, s.observation, {});
  ASSERT_TRUE(prediction.ok()) << prediction.status().message();
  const NetworkConfig c = NetConfig("dftr-tiny.yaml");
  const pipeline::FieldPrediction& p = *prediction;
  ASSERT_EQ(p.num_points(), c.num_points);
  EXPECT_TRUE(p.has_center);
  EXPECT_TRUE(p.offsets_have_magnitude);
  ASSERT_EQ(static_cast<int>(p.offsets.size()), p.num_fields());
  ASSERT_EQ(static_cast<int>(p.confidences.size()), p.num_fields());
  ASSERT_EQ(p.label_scores.size(), p.labels.size());
  for (int i = 0; i < p.num_points(); ++i) {
    EXPECT_GE(p.labels[i], 0);
    EXPECT_LT(p.labels[i], c.num_classes);
    EXPECT_GE(p.label_scores[i], 1.0f / c.num_classes - 1e-6f);  // the argmax probability
    EXPECT_LE(p.label_scores[i], 1.0f);
  }
  for (int f = 0; f < p.num_fields(); ++f) {
    EXPECT_EQ(p.offsets[f].rows(), c.num_points);
    EXPECT_TRUE(p.offsets[f].allFinite());
    EXPECT_GT(p.confidences[f].minCoeff(), 0.0f);
    EXPECT_LE(p.confidences[f].maxCoeff(), 1.0f);
  }
  const auto provides = composed->predictor().Provides();
  for (const char* word : {"labels", "offsets", "offset_magnitude", "confidence", "center"}) {
    EXPECT_NE(std::find(provides.begin(), provides.end(), word), provides.end()) << word;
  }
  // The same seed through Network directly gives the same offsets (no hidden state).
  auto net = MakeNet(c, 0);
  ASSERT_NE(net, nullptr);
  net->eval();
  at::NoGradGuard no_grad;
  const at::Tensor offsets = net->Forward(s.input).value().offsets[0];
  for (int f = 0; f < p.num_fields(); ++f) {
    const at::Tensor ours = torch::from_blob(const_cast<float*>(p.offsets[f].data()), {c.num_points, 3});
    EXPECT_TRUE(at::allclose(ours, offsets[f], 1e-5, 1e-6)) << "field " << f;
  }
}

// predictor/learned on the tiny sample through the real plugin, with `overrides` on
// configs/dftr-tiny.yaml; nullopt and `*error` set when composing or predicting fails.
std::optional<pipeline::FieldPrediction> PredictTiny(const std::vector<std::string>& overrides, std::string* error) {
  const Sample& s = TinySample();
  const pipeline::LoadedConfig loaded = LoadConfig("dftr-tiny.yaml", overrides);
  util::Diagnostics diagnostics;
  auto composed = pipeline::Pipeline::Compose(loaded.options, GetPlugins().registry, diagnostics);
  if (composed == nullptr) {
    *error = diagnostics.ToString();
    return std::nullopt;
  }
  auto prediction = composed->predictor().Predict(s.frame, s.observation, {});
  if (!prediction.ok()) {
    *error = prediction.status().message();
    return std::nullopt;
  }
  return std::move(prediction).value();
}

// precision: bf16 (torch's CPU autocast in bfloat16) against float32, the shipped weights on the
// same observation through the real plugin: the labels agree almost everywhere and the offsets
// move by millimetres (bfloat16 keeps 8 significant bits; the bounds are loose on purpose: they
// catch a broken cast, e.g. offsets left in bfloat16 layout or a wrong head, not rounding).
TEST(LearnedPredictor, Bf16IsCloseToFloat32) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  if (const std::string why = nn::Bf16Unavailable(); !why.empty()) GTEST_SKIP() << why;
  std::string error;
  const auto f32 = PredictTiny({"predictor.params.precision=float32"}, &error);
  ASSERT_TRUE(f32.has_value()) << error;
  const auto b16 = PredictTiny({"predictor.params.precision=bf16"}, &error);
  ASSERT_TRUE(b16.has_value()) << error;
  const int n = f32->num_points();
  ASSERT_EQ(b16->num_points(), n);
  int same = 0;
  for (int i = 0; i < n; ++i) same += f32->labels[i] == b16->labels[i] ? 1 : 0;
  EXPECT_GE(same, 0.95 * n) << "labels agree on " << same << " of " << n << " points";
  std::printf("bf16 vs float32: labels agree on %d of %d points; per field, offset change mean / max (mm):", same, n);
  for (int f = 0; f < f32->num_fields(); ++f) {
    const Eigen::VectorXf change = (f32->offsets[f] - b16->offsets[f]).rowwise().norm();
    std::printf(" %.2f/%.1f", 1e3 * change.mean(), 1e3 * change.maxCoeff());
  }
  std::printf("\n");
  for (int f = 0; f < f32->num_fields(); ++f) {
    const double mean_mm = 1e3 * (f32->offsets[f] - b16->offsets[f]).rowwise().norm().mean();
    EXPECT_LT(mean_mm, 5.0) << "field " << f;
    EXPECT_GT(mean_mm, 0.0) << "field " << f << ": bf16 gave float32's offsets exactly (autocast not active?)";
    EXPECT_LT((f32->confidences[f] - b16->confidences[f]).cwiseAbs().mean(), 0.02) << "field " << f;
  }
}

// Without AVX-512 BF16 (forced here with POSEVOTE_ASSUME_NO_BF16, nn::Bf16Unavailable's test hook)
// precision: bf16 is refused when the pipeline is composed (the CLI's exit 2), naming the option,
// what is missing and the way out; float32 still composes.
TEST(LearnedPredictor, Bf16IsRefusedWithoutAvx512Bf16) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  ASSERT_EQ(setenv("POSEVOTE_ASSUME_NO_BF16", "1", 1), 0);
  EXPECT_NE(nn::Bf16Unavailable().find("AVX-512 BF16"), std::string::npos);
  std::string error;
  const auto b16 = PredictTiny({"predictor.params.precision=bf16"}, &error);
  std::string f32_error;
  const auto f32 = PredictTiny({"predictor.params.precision=float32"}, &f32_error);
  ASSERT_EQ(unsetenv("POSEVOTE_ASSUME_NO_BF16"), 0);
  EXPECT_FALSE(b16.has_value());
  for (const char* word : {"precision bf16", "AVX-512 BF16", "avx512_bf16", "use precision: float32"}) {
    EXPECT_NE(error.find(word), std::string::npos) << word << " not in: " << error;
  }
  EXPECT_TRUE(f32.has_value()) << f32_error;
}

// batchnorm: frame normalises every BatchNorm layer with the frame's own statistics: the
// prediction equals a forward of the same weights with only the BatchNorm layers in training mode
// (dropout stays off), and does not depend on the saved running statistics (weights whose running
// statistics are scaled give the same fields, while `running` changes).
TEST(LearnedPredictor, FrameBatchNormUsesTheFramesStatisticsNotTheSavedOnes) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  const Sample& s = TinySample();
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"), 42);
  ASSERT_NE(net, nullptr);
  const std::string saved = TempPath("bn_saved.pt"), scaled = TempPath("bn_scaled.pt");
  ASSERT_TRUE(net->Save(saved).ok());
  {
    at::NoGradGuard no_grad;
    for (auto& [name, t] : net->NamedTensors()) {
      if (name.ends_with("running_var")) t.mul_(25.0);
      if (name.ends_with("running_mean")) t.add_(0.5);
    }
  }
  ASSERT_TRUE(net->Save(scaled).ok());
  const auto predict = [&](const std::string& weights, const std::string& mode) {
    const pipeline::LoadedConfig loaded =
        LoadConfig("dftr-tiny.yaml", {"predictor.params.weights=" + weights, "predictor.params.batchnorm=" + mode});
    util::Diagnostics diagnostics;
    auto composed = pipeline::Pipeline::Compose(loaded.options, GetPlugins().registry, diagnostics);
    EXPECT_NE(composed, nullptr) << diagnostics.ToString();
    auto prediction = composed->predictor().Predict(s.frame, s.observation, {});
    EXPECT_TRUE(prediction.ok()) << prediction.status().message();
    return std::move(prediction).value();
  };
  const auto mean_change_mm = [](const pipeline::FieldPrediction& a, const pipeline::FieldPrediction& b) {
    double sum = 0;
    for (int f = 0; f < a.num_fields(); ++f) sum += 1e3 * (a.offsets[f] - b.offsets[f]).rowwise().norm().mean();
    return sum / a.num_fields();
  };
  const pipeline::FieldPrediction frame_saved = predict(saved, "frame"), frame_scaled = predict(scaled, "frame");
  const pipeline::FieldPrediction running_saved = predict(saved, "running"), running_scaled = predict(scaled, "running");
  EXPECT_LT(mean_change_mm(frame_saved, frame_scaled), 1e-3) << "frame statistics must not read the saved ones";
  EXPECT_GT(mean_change_mm(running_saved, running_scaled), 1.0) << "the saved statistics should matter in running mode";
  EXPECT_GT(mean_change_mm(frame_saved, running_saved), 1e-3) << "batchnorm: frame changed nothing";

  // The independent computation: the saved weights, eval mode, then the BatchNorm layers alone in
  // training mode (batch statistics of this batch of one).
  auto reference = MakeNet(NetConfig("dftr-tiny.yaml"), 7);
  ASSERT_NE(reference, nullptr);
  ASSERT_TRUE(reference->Load(saved).ok());
  reference->eval();
  for (const auto& m : reference->module()->modules(/*include_self=*/true)) {
    if (m->as<torch::nn::BatchNorm1dImpl>() || m->as<torch::nn::BatchNorm2dImpl>()) m->train(true);
  }
  at::NoGradGuard no_grad;
  const at::Tensor offsets = reference->Forward(s.input).value().offsets[0].contiguous();  // F×N×3
  for (int f = 0; f < frame_saved.num_fields(); ++f) {
    const at::Tensor ours = torch::from_blob(const_cast<float*>(frame_saved.offsets[f].data()), {offsets.size(1), 3});
    EXPECT_TRUE(at::allclose(ours, offsets[f], 1e-4, 1e-5)) << "field " << f;
  }
  std::filesystem::remove(saved);
  std::filesystem::remove(scaled);
}

TEST(LearnedPredictor, LoadsItsCheckpointAndNamesAMissingWeightsFile) {
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"), 42);
  ASSERT_NE(net, nullptr);
  const std::string path = TempPath("predictor.pt");
  ASSERT_TRUE(net->Save(path).ok());
  {
    const pipeline::LoadedConfig loaded = LoadConfig("dftr-tiny.yaml", {"predictor.params.weights=" + path});
    util::Diagnostics diagnostics;
    auto composed = pipeline::Pipeline::Compose(loaded.options, GetPlugins().registry, diagnostics);
    ASSERT_NE(composed, nullptr) << diagnostics.ToString();
    const Sample& s = TinySample();
    auto prediction = composed->predictor().Predict(s.frame, s.observation, {});
    ASSERT_TRUE(prediction.ok()) << prediction.status().message();
    net->eval();
    at::NoGradGuard no_grad;
    const at::Tensor center = net->Forward(s.input).value().offsets[0][net->num_keypoints()];
    const at::Tensor ours = torch::from_blob(const_cast<float*>(prediction->offsets.back().data()), center.sizes());
    EXPECT_TRUE(at::allclose(ours, center, 1e-5, 1e-6));
  }
  {
    const std::string missing = TempPath("no_such_weights.pt");
    const pipeline::LoadedConfig loaded = LoadConfig("dftr-tiny.yaml", {"predictor.params.weights=" + missing});
    util::Diagnostics diagnostics;
    auto composed = pipeline::Pipeline::Compose(loaded.options, GetPlugins().registry, diagnostics);
    EXPECT_EQ(composed, nullptr);
    EXPECT_NE(diagnostics.ToString().find(missing), std::string::npos) << diagnostics.ToString();
  }
  std::filesystem::remove(path);
}

// ---- learning --------------------------------------------------------------------------------

TEST(NetworkLearning, TinyNetworkFitsTheOffsetsOfOneFrame) {
  // The smallest sign that the graph, the loss and the targets fit together: 30 Adam steps on one
  // frame bring the median offset error of its foreground points well below the offsets' own
  // size. (With head final_init_gain 1, pt_utils' init, the offsets start near 2 m and the same
  // 30 steps end at about 60 mm; with the default 0.01 at about 13 mm: docs/training.md.)
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  const Sample& s = TinySample();
  const pipeline::LoadedConfig loaded = LoadConfig("dftr-tiny.yaml");
  auto net = MakeNet(nn::NetworkConfigFromParams(loaded.options.predictor.params).value(), 5);
  ASSERT_NE(net, nullptr);
  auto targets = nn::ComputePointTargets(s.frame, s.observation, s.objects, net->num_keypoints());
  ASSERT_TRUE(targets.ok()) << targets.status().message();
  const std::int64_t n = s.observation.points.rows(), f = net->num_keypoints() + 1;
  at::Tensor target_offsets = torch::zeros({1, f, n, 3});
  for (std::int64_t k = 0; k < f; ++k) {
    std::copy(targets->offsets[k].data(), targets->offsets[k].data() + n * 3, target_offsets.data_ptr<float>() + k * n * 3);
  }
  at::Tensor labels = torch::zeros({1, n}, torch::kLong);
  for (std::int64_t i = 0; i < n; ++i) labels[0][i] = targets->labels[static_cast<std::size_t>(i)];
  const at::Tensor foreground = labels[0] > 0;
  ASSERT_GT(foreground.sum().item<int>(), 100);
  const double target_size = target_offsets[0].norm(2, 2).index({torch::indexing::Slice(), foreground}).median().item<double>();
  torch::manual_seed(5);
  torch::optim::Adam adam(net->module()->parameters(), torch::optim::AdamOptions(1e-3));
  net->train(true);
  double error = 0;
  for (int step = 0; step <= 30; ++step) {
    const nn::VectorFieldHead::Output out = net->Forward(s.input).value();
    if (step == 30) {
      at::NoGradGuard no_grad;
      error = (out.offsets[0] - target_offsets[0]).norm(2, 2).index({torch::indexing::Slice(), foreground}).median().item<double>();
      break;
    }
    const nn::LossTerms terms = nn::ComputeLoss(out, {labels, target_offsets}, loaded.options.train.loss);
    adam.zero_grad();
    terms.total.backward();
    adam.step();
  }
  EXPECT_LT(error, 0.025) << "median offset error after 30 steps, m";
  EXPECT_LT(error, 0.4 * target_size) << "target offsets' median length " << target_size << " m";
}

// ---- the whole pipeline -------------------------------------------------------------------

TEST(LearnedPipeline, TinyConfigRunsEndToEndOnASyntheticFrame) {
  // configs/dftr-tiny.yaml composed as shipped: predictor/learned + voter/wvwv + solver/kabsch,
  // Pipeline::Run (its own preprocessing) on a RenderSyntheticFrame frame. The weights are
  // random, so the poses are meaningless; what is checked is that every stage runs and hands on
  // well-formed data.
  ASSERT_TRUE(TinySample().ok) << kNoSample;
  const pipeline::LoadedConfig loaded = LoadConfig("dftr-tiny.yaml");
  EXPECT_EQ(loaded.options.predictor.type, "predictor/learned");
  EXPECT_EQ(loaded.options.voter.type, "voter/wvwv");
  EXPECT_EQ(loaded.options.solver.type, "solver/kabsch");
  util::Diagnostics diagnostics;
  auto composed = pipeline::Pipeline::Compose(loaded.options, GetPlugins().registry, diagnostics);
  ASSERT_NE(composed, nullptr) << diagnostics.ToString();
  const Sample& s = TinySample();
  auto result = composed->Run(s.frame, s.objects);
  ASSERT_TRUE(result.ok()) << result.status().message();
  const NetworkConfig c = NetConfig("dftr-tiny.yaml");
  const pipeline::FieldPrediction& p = result->prediction;
  ASSERT_EQ(p.num_points(), c.num_points);
  ASSERT_EQ(p.num_keypoints, 8);
  ASSERT_TRUE(p.has_center);
  // Run's own preprocessing gives the observation the sample was built from (seeded), so its
  // offsets are the predictor's on that observation.
  auto direct = composed->predictor().Predict(s.frame, s.observation, s.objects);
  ASSERT_TRUE(direct.ok()) << direct.status().message();
  ASSERT_EQ(direct->offsets.size(), p.offsets.size());
  for (std::size_t f = 0; f < p.offsets.size(); ++f) {
    EXPECT_TRUE(p.offsets[f].isApprox(direct->offsets[f], 1e-5f)) << "field " << f;
  }
  // One PoseEstimate per object that has labelled points, none for the background or for
  // classes without a model; each usable pose is a proper rigid transform fit to K+1 keypoints.
  std::set<int> labelled;
  for (const auto label : p.labels) {
    if (label > 0 && s.objects.count(static_cast<int>(label))) labelled.insert(static_cast<int>(label));
  }
  std::set<int> posed;
  int usable = 0;
  for (const pipeline::PoseEstimate& pose : result->poses) {
    EXPECT_TRUE(posed.insert(pose.obj_id).second) << "two poses for object " << pose.obj_id;
    EXPECT_TRUE(labelled.count(pose.obj_id)) << "a pose for object " << pose.obj_id << ", which has no points";
    if (!pose.status.ok()) continue;
    ++usable;
    const Eigen::Matrix3d& r = pose.cam_from_obj.rotation;
    EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-9) << pose.obj_id;
    EXPECT_NEAR(r.determinant(), 1.0, 1e-9) << pose.obj_id;
    EXPECT_TRUE(pose.cam_from_obj.translation.allFinite()) << pose.obj_id;
    EXPECT_EQ(pose.keypoints.positions.rows(), p.num_fields()) << pose.obj_id;
    EXPECT_GE(pose.score, 0.0);
    EXPECT_LE(pose.score, 1.0);
  }
  EXPECT_FALSE(labelled.empty()) << "the random network labelled every point background";
  EXPECT_GT(usable, 0) << "no object got a usable pose";
  for (const char* stage : {"preprocess", "predict", "vote", "solve"}) {
    bool found = false;
    for (const auto& [name, ms] : result->timings.stages_ms) found = found || name == stage;
    EXPECT_TRUE(found) << "no timing for " << stage;
  }
}

}  // namespace
}  // namespace posevote
