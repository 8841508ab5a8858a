// The FFB6D and PVN3D networks of configs/ffb6d*.yaml and configs/pvn3d*.yaml (issue 6), composed
// by nn::Network from the real plugin libraries (through the real loader), on seeded synthetic
// frames preprocessed by each config's own pipeline: the stage tables at tiny and paper sizes,
// forward shapes, gradients to every parameter, seeding, checkpoint round trips, the MeanShift
// default and the one-`--set` switch to WVWV, and the import of reference-named state dicts.
// One full-size forward per network (each takes tens of seconds on a 2-core machine).
#include <torch/torch.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <unistd.h>

#include "posevote/nn/input.h"
#include "posevote/nn/loss.h"
#include "posevote/nn/network.h"
#include "posevote/nn/sync_batch_norm.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/synth/scene.h"
#include "posevote/plugin/loader.h"
#include "../network/network_test_util.h"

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

const Sample& TinySample(const std::string& config) {
  static std::map<std::string, Sample*> samples;
  auto it = samples.find(config);
  if (it == samples.end()) {
    auto* sample = new Sample();
    MakeSample(config, 3, *sample);
    it = samples.emplace(config, sample).first;
  }
  return *it->second;
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("posevote_ffb6d_pvn3d_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

const std::vector<std::string> kTinyConfigs = {"ffb6d-tiny.yaml", "pvn3d-tiny.yaml"};
const std::vector<std::string> kStages = {"ds0", "ds1", "ds2", "ds3", "up0", "up1", "up2", "up3"};

// ---- composition -----------------------------------------------------------------------------

// train.sync_batchnorm reaches every BatchNorm (PointNet++, the FFB6D fusion, the heads).
TEST(TinyNetworks, EveryBatchNormCanSynchronise) {
  for (const std::string& name : kTinyConfigs) {
    auto net = MakeNet(NetConfig(name));
    ASSERT_NE(net, nullptr) << name;
    const nn::BatchNormLayers found = nn::FindBatchNormLayers(*net->module());
    EXPECT_TRUE(found.plain.empty()) << name << ": " << found.plain.front();
    EXPECT_GT(found.synchronisable, 10) << name;
  }
}

TEST(Ffb6dNetwork, FullConfigHasTheFusionChannelTableAtAllSevenStages) {
  auto net = MakeNet(NetConfig("ffb6d.yaml"));
  ASSERT_NE(net, nullptr);
  // docs/references.md §3.7: encoder RGB [64,128,512,1024] / points [64,128,256,512] at 19200/4800/4800/4800
  // pixels and 3200/800/200/50 points; decoder RGB [256,64,64] / points [256,128,64] at
  // 19200/76800/76800 pixels and 200/800/3200 points.
  const std::vector<int> rgb = {64, 128, 512, 1024, 256, 64, 64};
  const std::vector<int> pts = {64, 128, 256, 512, 256, 128, 64};
  const std::vector<int> pixels = {19200, 4800, 4800, 4800, 19200, 76800, 76800};
  const std::vector<int> points = {3200, 800, 200, 50, 200, 800, 3200};
  const auto tensors = net->NamedTensors();
  for (std::size_t i = 0; i < 7; ++i) {
    const auto& st = net->stages()[i];
    EXPECT_EQ(st.fusion_key, "fusion/ffb6d") << st.stage;
    EXPECT_EQ(st.rgb.image_channels, rgb[i]) << st.stage;
    EXPECT_EQ(st.point.point_channels, pts[i]) << st.stage;
    EXPECT_EQ(st.rgb.image_height * st.rgb.image_width, pixels[i]) << st.stage;
    EXPECT_EQ(st.point.num_points, points[i]) << st.stage;
    const std::string p = "fusion." + st.stage + ".";
    EXPECT_EQ(tensors.at(p + "r2p_pre.conv.weight").sizes(), (c10::IntArrayRef{pts[i], rgb[i], 1, 1})) << st.stage;
    EXPECT_EQ(tensors.at(p + "r2p_fuse.conv.weight").sizes(), (c10::IntArrayRef{pts[i], 2 * pts[i], 1, 1}));
    EXPECT_EQ(tensors.at(p + "p2r_pre.conv.weight").sizes(), (c10::IntArrayRef{rgb[i], pts[i], 1, 1}));
    EXPECT_EQ(tensors.at(p + "p2r_fuse.conv.weight").sizes(), (c10::IntArrayRef{rgb[i], 2 * rgb[i], 1, 1}));
  }
  EXPECT_TRUE(net->stages()[7].fusion_key.empty());
  // Concat of 64 + 64 into the 128-wide heads without confidences.
  EXPECT_EQ(tensors.at("head.kp_ofst_layer.0.weight").sizes(), (c10::IntArrayRef{128, 128, 1}));
  EXPECT_EQ(tensors.count("head.kp_ofst_score_layer.0.weight"), 0u);
}

TEST(Pvn3dNetwork, FullConfigHasThePointNet2StageTable) {
  auto net = MakeNet(NetConfig("pvn3d.yaml"));
  ASSERT_NE(net, nullptr);
  const std::vector<std::pair<int, int>> expected = {{96, 2048}, {256, 1024}, {512, 512}, {1024, 128},
                                                     {512, 512}, {512, 1024}, {256, 2048}, {128, 12288}};
  for (std::size_t i = 0; i < 8; ++i) {
    EXPECT_EQ(net->stages()[i].point.point_channels, expected[i].first) << kStages[i];
    EXPECT_EQ(net->stages()[i].point.num_points, expected[i].second) << kStages[i];
    EXPECT_TRUE(net->stages()[i].fusion_key.empty());
  }
  // PVN3D's image branch ends in final = conv1×1 64→128 (no LogSoftmax) at full resolution.
  EXPECT_EQ(net->stages()[7].rgb.image_channels, 128);
  EXPECT_EQ(net->stages()[6].rgb.image_channels, 64);
  const auto tensors = net->NamedTensors();
  EXPECT_EQ(tensors.at("rgb_backbone.final.0.weight").sizes(), (c10::IntArrayRef{128, 64, 1, 1}));
  // DenseFusion over 128 (image) + 128 (points): 256 + 512 + 1024 = 1792 (docs/references.md §3.8).
  EXPECT_EQ(tensors.at("head.rgbd_seg_layer.0.weight").sizes(), (c10::IntArrayRef{1024, 1792, 1}));
  // Heads: seg 1792→1024→512→128→22, kp →1024→512→256→24, ctr →1024→512→128→3.
  EXPECT_EQ(tensors.at("head.rgbd_seg_layer.6.weight").sizes(), (c10::IntArrayRef{128, 512, 1}));
  EXPECT_EQ(tensors.at("head.rgbd_seg_layer.9.weight").sizes(), (c10::IntArrayRef{22, 128, 1}));
  EXPECT_EQ(tensors.at("head.kp_ofst_layer.6.weight").sizes(), (c10::IntArrayRef{256, 512, 1}));
  EXPECT_EQ(tensors.at("head.kp_ofst_layer.9.weight").sizes(), (c10::IntArrayRef{24, 256, 1}));
  EXPECT_EQ(tensors.at("head.ctr_ofst_layer.9.weight").sizes(), (c10::IntArrayRef{3, 128, 1}));
  // The reference PVN3D's state_dict holds 39 185 800 parameters (FFB6D's README rounds it to
  // 39.2 M); 585 876 of them are modules its forward never uses (the ResNet's ImageNet fc, PSPNet's
  // final_seg and classifier: docs/network.md, "Parameter counts"), so ours has the rest.
  EXPECT_EQ(net->num_parameters(), 39'185'800 - 513'000 - 1'430 - 71'446);
}

TEST(TinyNetworks, StagesHaveTheScaledLayout) {
  for (const std::string& name : kTinyConfigs) {
    const NetworkConfig c = NetConfig(name);
    auto net = MakeNet(c);
    ASSERT_NE(net, nullptr) << name;
    std::vector<std::string> names;
    for (const auto& s : net->stages()) names.push_back(s.stage);
    EXPECT_EQ(names, kStages) << name;
    EXPECT_EQ(c.image_height, 120);
    EXPECT_EQ(c.num_points, 2048);
    EXPECT_EQ(c.num_classes, 7);
    // Image strides of docs/references.md §1.2; points: RandLA's ratio-4 levels (FFB6D) or the configured
    // set abstraction centres 512/256/128/32 (PVN3D-tiny).
    const std::vector<int> stride = {4, 8, 8, 8, 4, 2, 2, 1};
    const bool ffb6d = name.starts_with("ffb6d");
    const std::vector<int> points = ffb6d ? std::vector<int>{512, 128, 32, 8, 32, 128, 512, 2048}
                                          : std::vector<int>{512, 256, 128, 32, 128, 256, 512, 2048};
    const auto tensors = net->NamedTensors();
    for (std::size_t i = 0; i < names.size(); ++i) {
      const auto& st = net->stages()[i];
      EXPECT_EQ(st.rgb.image_height, 120 / stride[i]) << name << " " << names[i];
      EXPECT_EQ(st.rgb.image_width, 160 / stride[i]) << name << " " << names[i];
      EXPECT_EQ(st.point.num_points, points[i]) << name << " " << names[i];
      EXPECT_EQ(st.fusion_key, ffb6d && i < 7 ? "fusion/ffb6d" : "") << name << " " << names[i];
      if (ffb6d && i < 7) {  // the fusion layers follow the width-scaled stage channels
        const int cr = st.rgb.image_channels, cp = st.point.point_channels;
        EXPECT_EQ(tensors.at("fusion." + names[i] + ".p2r_fuse.conv.weight").sizes(), (c10::IntArrayRef{cr, 2 * cr, 1, 1}));
        EXPECT_EQ(tensors.at("fusion." + names[i] + ".r2p_pre.conv.weight").sizes(), (c10::IntArrayRef{cp, cr, 1, 1}));
      }
    }
    EXPECT_LE(net->num_parameters() * 4, 20'000'000) << name;
  }
}

// ---- forward -----------------------------------------------------------------------------------

void ExpectHeadShapes(const nn::VectorFieldHead::Output& out, const NetworkConfig& c, int k, const std::string& name) {
  const int n = c.num_points;
  EXPECT_EQ(out.seg_logits.sizes(), (c10::IntArrayRef{1, c.num_classes, n})) << name;
  EXPECT_EQ(out.offsets.sizes(), (c10::IntArrayRef{1, k + 1, n, 3})) << name;
  EXPECT_FALSE(out.confidences.defined()) << name << ": the references have no confidence heads";
  EXPECT_TRUE(torch::isfinite(out.seg_logits).all().item<bool>()) << name;
  EXPECT_TRUE(torch::isfinite(out.offsets).all().item<bool>()) << name;
}

TEST(TinyNetworks, ForwardGivesTheHeadShapesAndTimesEveryStage) {
  for (const std::string& name : kTinyConfigs) {
    const Sample& s = TinySample(name);
    ASSERT_TRUE(s.ok) << name;
    const NetworkConfig c = NetConfig(name);
    auto net = MakeNet(c);
    ASSERT_NE(net, nullptr);
    net->eval();
    std::vector<std::string> timed;
    net->set_timing_hook([&](const std::string& stage, double) { timed.push_back(stage); });
    at::NoGradGuard no_grad;
    ExpectHeadShapes(net->Forward(s.input).value(), c, net->num_keypoints(), name);
    std::vector<std::string> expected = {"begin"};
    expected.insert(expected.end(), kStages.begin(), kStages.end());
    expected.insert(expected.end(), {"final_fusion", "head"});
    EXPECT_EQ(timed, expected) << name;
  }
}

TEST(TinyNetworks, GradientsReachEveryParameter) {
  for (const std::string& name : kTinyConfigs) {
    const Sample& s = TinySample(name);
    ASSERT_TRUE(s.ok) << name;
    auto net = MakeNet(NetConfig(name), 1);
    ASSERT_NE(net, nullptr);
    net->train();
    torch::manual_seed(5);
    const auto out = net->Forward(s.input).value();
    const at::Tensor loss = (out.seg_logits * torch::randn_like(out.seg_logits)).sum() +
                            (out.offsets * torch::randn_like(out.offsets)).sum();
    loss.backward();
    int checked = 0;
    for (const auto& p : net->module()->named_parameters()) {
      ASSERT_TRUE(p.value().grad().defined()) << name << ": " << p.key() << " has no gradient";
      EXPECT_GT(p.value().grad().abs().max().item<float>(), 0.0f) << name << ": " << p.key() << " has a zero gradient";
      ++checked;
    }
    EXPECT_GT(checked, 50) << name;
  }
}

TEST(TinyNetworks, SameSeedGivesIdenticalWeightsAndOutputs) {
  for (const std::string& name : kTinyConfigs) {
    const Sample& s = TinySample(name);
    ASSERT_TRUE(s.ok) << name;
    const NetworkConfig c = NetConfig(name);
    auto a = MakeNet(c, 7), b = MakeNet(c, 7), other = MakeNet(c, 8);
    ASSERT_TRUE(a && b && other);
    EXPECT_TRUE(SameTensors(a->NamedTensors(), b->NamedTensors())) << name;
    EXPECT_FALSE(SameTensors(a->NamedTensors(), other->NamedTensors())) << name;
    a->eval();
    b->eval();
    at::NoGradGuard no_grad;
    const auto oa = a->Forward(s.input).value(), ob = b->Forward(s.input).value();
    EXPECT_TRUE(at::equal(oa.seg_logits, ob.seg_logits)) << name;
    EXPECT_TRUE(at::equal(oa.offsets, ob.offsets)) << name;
  }
}

// A param recorded in the checkpoint is compared even at a value that is another's default: a
// PVN3D-tiny checkpoint (final: pvn3d) does not load into the same graph with final: ffb6d.
TEST(TinyNetworks, CheckpointWithPvn3dFinalRefusesTheFfb6dFinal) {
  auto a = MakeNet(NetConfig("pvn3d-tiny.yaml"));
  ASSERT_NE(a, nullptr);
  const std::string path = TempPath("final.pt");
  ASSERT_TRUE(a->Save(path).ok());
  auto c = nn::NetworkConfigFromParams(
      LoadConfig("pvn3d-tiny.yaml", {"predictor.params.rgb_backbone.params.final=ffb6d"}).options.predictor.params);
  ASSERT_TRUE(c.ok()) << c.status().message();
  auto b = MakeNet(*c);
  ASSERT_NE(b, nullptr);
  const util::Status loaded = b->Load(path);
  EXPECT_FALSE(loaded.ok());
  EXPECT_NE(loaded.message().find("final: pvn3d"), std::string::npos) << loaded.message();
  std::filesystem::remove(path);
}

TEST(TinyNetworks, SaveLoadRoundTripsExactly) {
  for (const std::string& name : kTinyConfigs) {
    const Sample& s = TinySample(name);
    ASSERT_TRUE(s.ok) << name;
    const NetworkConfig c = NetConfig(name);
    auto a = MakeNet(c, 1), b = MakeNet(c, 2);
    ASSERT_TRUE(a && b);
    a->train();
    { at::NoGradGuard no_grad; a->Forward(s.input).value(); }  // batch-norm statistics off their initial values
    const std::string path = TempPath("roundtrip.pt");
    ASSERT_TRUE(a->Save(path).ok());
    EXPECT_FALSE(SameTensors(a->NamedTensors(), b->NamedTensors()));
    const util::Status loaded = b->Load(path);
    ASSERT_TRUE(loaded.ok()) << loaded.message();
    EXPECT_TRUE(SameTensors(a->NamedTensors(), b->NamedTensors())) << name;
    a->eval();
    b->eval();
    at::NoGradGuard no_grad;
    EXPECT_TRUE(at::equal(a->Forward(s.input).value().offsets, b->Forward(s.input).value().offsets)) << name;
    std::filesystem::remove(path);
  }
}

TEST(TinyNetworks, TrainingLossWithoutConfidencesIsTheReferenceL1) {
  // FFB6D/PVN3D have no confidence heads: ComputeLoss then uses their of_l1_loss,
  // Σ_i∈F Σ_d |o − o*| / (|F| + 1e-3) per field, checked here against a loop.
  const Sample& s = TinySample("ffb6d-tiny.yaml");
  ASSERT_TRUE(s.ok);
  auto net = MakeNet(NetConfig("ffb6d-tiny.yaml"), 3);
  ASSERT_NE(net, nullptr);
  net->train();
  const auto out = net->Forward(s.input).value();
  ASSERT_FALSE(out.confidences.defined());
  torch::manual_seed(6);
  nn::LossTargets targets;
  const int64_t n = out.offsets.size(2), fields = out.offsets.size(1);
  targets.labels = torch::randint(0, 7, {1, n}, torch::kLong);
  targets.offsets = torch::randn_like(out.offsets) * 0.05;
  const pipeline::LossOptions options;
  const nn::LossTerms terms = nn::ComputeLoss(out, targets, options);
  const at::Tensor o = out.offsets.detach(), t = targets.offsets;
  double foreground = 0, kp = 0, ctr = 0;
  for (int64_t i = 0; i < n; ++i) foreground += targets.labels[0][i].item<int64_t>() > 0 ? 1 : 0;
  const at::Tensor diff = (o - t).abs().sum(3)[0];  // F×N
  for (int64_t f = 0; f < fields; ++f) {
    double sum = 0;
    for (int64_t i = 0; i < n; ++i) {
      if (targets.labels[0][i].item<int64_t>() > 0) sum += diff[f][i].item<double>();
    }
    (f + 1 < fields ? kp : ctr) += sum / (foreground + 1e-3);
  }
  EXPECT_NEAR(terms.kp.item<double>(), kp, 1e-4 * kp);
  EXPECT_NEAR(terms.ctr.item<double>(), ctr, 1e-4 * ctr);
  terms.total.backward();
  const auto params = net->module()->named_parameters();
  EXPECT_TRUE(params["head.kp_ofst_layer.0.weight"].grad().defined());
}

TEST(Ffb6dNetwork, WithoutFusionIndicesTheForwardNamesTheMissingIndices) {
  const Sample& s = TinySample("ffb6d-tiny.yaml");
  ASSERT_TRUE(s.ok);
  auto net = MakeNet(NetConfig("ffb6d-tiny.yaml"));
  ASSERT_NE(net, nullptr);
  nn::NetworkInput input = s.input;
  input.r2p_ds.clear();
  input.p2r_ds.clear();
  net->eval();
  at::NoGradGuard no_grad;
  const auto out = net->Forward(input);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), util::StatusCode::kInvalidArgument);
  const std::string& m = out.status().message();
  EXPECT_NE(m.find("fusion/ffb6d at stage 'ds0'"), std::string::npos) << m;
  EXPECT_NE(m.find("fusion_indices: true"), std::string::npos) << m;
}

// One full-size forward per network (tens of seconds each on 2 cores).
TEST(FullNetworks, OneForwardEachGivesTheHeadShapes) {
  for (const std::string name : {"ffb6d.yaml", "pvn3d.yaml"}) {
    Sample s;
    MakeSample(name, 5, s);
    ASSERT_TRUE(s.ok) << name;
    const NetworkConfig c = NetConfig(name);
    auto net = MakeNet(c);
    ASSERT_NE(net, nullptr);
    net->eval();
    at::NoGradGuard no_grad;
    ExpectHeadShapes(net->Forward(s.input).value(), c, net->num_keypoints(), name);
  }
}

// ---- pipelines: MeanShift by default, WVWV with one --set ----------------------------------------

TEST(TinyPipelines, MeanShiftByDefaultAndWvwvWithOneSet) {
  for (const std::string& name : kTinyConfigs) {
    const Sample& s = TinySample(name);
    ASSERT_TRUE(s.ok) << name;
    for (const bool wvwv : {false, true}) {
      const std::vector<std::string> overrides =
          wvwv ? std::vector<std::string>{"voter.type=voter/wvwv"} : std::vector<std::string>{};
      const pipeline::LoadedConfig loaded = LoadConfig(name, overrides);
      EXPECT_EQ(loaded.options.voter.type, wvwv ? "voter/wvwv" : "voter/meanshift") << name;
      util::Diagnostics diagnostics;
      auto composed = pipeline::Pipeline::Compose(loaded.options, GetPlugins().registry, diagnostics);
      ASSERT_NE(composed, nullptr) << name << (wvwv ? " + wvwv: " : ": ") << diagnostics.ToString();
      auto result = composed->Run(s.frame, s.objects);
      ASSERT_TRUE(result.ok()) << name << ": " << result.status().message();
      EXPECT_EQ(result->prediction.num_points(), 2048);
      EXPECT_EQ(result->prediction.num_keypoints, 8);
      for (const pipeline::PoseEstimate& pose : result->poses) {
        if (!pose.status.ok()) continue;
        const Eigen::Matrix3d& r = pose.cam_from_obj.rotation;
        EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-9) << name;
      }
    }
  }
}

TEST(TinyPipelines, ComposeRefusesFfb6dFusionWithoutFusionIndicesNamingBothSides) {
  const pipeline::LoadedConfig loaded = LoadConfig("ffb6d-tiny.yaml", {"preprocess.pyramid.fusion_indices=false"});
  util::Diagnostics diagnostics;
  EXPECT_EQ(pipeline::Pipeline::Compose(loaded.options, GetPlugins().registry, diagnostics), nullptr);
  const std::string text = diagnostics.ToString();
  EXPECT_NE(text.find("fusion/ffb6d"), std::string::npos) << text;
  EXPECT_NE(text.find("preprocess.pyramid.fusion_indices: false"), std::string::npos) << text;
  // With the indices (the shipped config) it composes; without an FFB6D block nothing is needed.
  util::Diagnostics ok;
  EXPECT_NE(pipeline::Pipeline::Compose(LoadConfig("ffb6d-tiny.yaml").options, GetPlugins().registry, ok), nullptr)
      << ok.ToString();
  EXPECT_NE(pipeline::Pipeline::Compose(LoadConfig("pvn3d-tiny.yaml").options, GetPlugins().registry, ok), nullptr)
      << ok.ToString();
}

// ---- reference state dicts --------------------------------------------------------------------------

// Our name → the reference FFB6D / PVN3D name, written out independently of ReferenceNameMap.
std::string ToReferenceName(const std::string& ours) {
  static const std::vector<std::pair<std::string, std::string>> common = {
      {"rgb_backbone.feats.conv1.", "cnn_pre_stages.0."},  {"rgb_backbone.feats.bn1.", "cnn_pre_stages.1."},
      {"rgb_backbone.feats.layer1.", "cnn_ds_stages.0."},  {"rgb_backbone.feats.layer2.", "cnn_ds_stages.1."},
      {"rgb_backbone.feats.layer3.", "cnn_ds_stages.2.0."}, {"rgb_backbone.feats.layer4.", "cnn_ds_stages.2.1."},
      {"rgb_backbone.psp.", "cnn_ds_stages.3.0."},         {"rgb_backbone.up_1.", "cnn_up_stages.0.0."},
      {"rgb_backbone.up_2.", "cnn_up_stages.1.0."},        {"rgb_backbone.final.", "cnn_up_stages.2.0."},
      {"rgb_backbone.up_3.", "cnn_up_stages.3.0."},        {"point_backbone.fc0.", "rndla_pre_stages."},
      {"point_backbone.dilated_res_blocks.", "rndla_ds_stages."}, {"point_backbone.decoder_blocks.", "rndla_up_stages."},
  };
  for (const auto& [from, to] : common) {
    if (ours.starts_with(from)) return to + ours.substr(from.size());
  }
  auto unwrap_bn = [](const std::string& rest) {  // our component "bn" → pytorch_utils' "normlayer.bn"
    std::string out;
    for (std::size_t start = 0;;) {
      const std::size_t dot = rest.find('.', start);
      const std::string part = rest.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
      out += (part == "bn" && dot != std::string::npos) ? "normlayer.bn" : part;
      if (dot == std::string::npos) return out;
      out += '.';
      start = dot + 1;
    }
  };
  if (ours.starts_with("fusion.")) {  // fusion.ds2.r2p_pre.bn.weight → ds_fuse_r2p_pre_layers.2.normlayer.bn.weight
    const std::string stage = ours.substr(7, 3);
    const std::size_t dot = ours.find('.', 11);
    const std::string layer = ours.substr(11, dot - 11);  // r2p_pre
    return stage.substr(0, 2) + "_fuse_" + layer + "_layers." + stage.substr(2) + "." + unwrap_bn(ours.substr(dot + 1));
  }
  if (ours.starts_with("point_backbone.")) return "pointnet2." + unwrap_bn(ours.substr(15));
  return "";
}

// PVN3D's names: cnn.model.<ours>, pointnet2.*, rgbd_feat.*, SEG_layer / KpOF_layer / CtrOf_layer.
std::string ToPvn3dName(const std::string& ours) {
  if (ours.starts_with("rgb_backbone.")) return "cnn.model." + ours.substr(13);
  if (ours.starts_with("final_fusion.")) return "rgbd_feat." + ours.substr(13);
  if (ours.starts_with("point_backbone.")) return ToReferenceName(ours);
  return "";
}

std::string HeadName(const std::string& ours, bool pvn3d) {
  // head.<layer>.<j>.x, j = 3i (conv) or 3i + 1 (batch norm) ← <layer>.i.conv.x / .i.normlayer.bn.x
  const std::string rest = ours.substr(5);
  const std::size_t a = rest.find('.'), b = rest.find('.', a + 1);
  const int j = std::stoi(rest.substr(a + 1, b - a - 1));
  std::string layer = rest.substr(0, a);
  if (pvn3d) {
    layer = layer == "rgbd_seg_layer" ? "SEG_layer" : layer == "kp_ofst_layer" ? "KpOF_layer" : "CtrOf_layer";
  }
  return layer + "." + std::to_string(j / 3) + (j % 3 == 0 ? ".conv" : ".normlayer.bn") + rest.substr(b);
}

c10::Dict<std::string, at::Tensor> ReferenceDict(const Network& net, bool pvn3d, std::map<std::string, at::Tensor>& values) {
  c10::Dict<std::string, at::Tensor> dict;
  torch::manual_seed(11);
  for (const auto& [name, t] : net.NamedTensors()) {
    const std::string ref = name.starts_with("head.") ? HeadName(name, pvn3d) : pvn3d ? ToPvn3dName(name) : ToReferenceName(name);
    EXPECT_FALSE(ref.empty()) << "no reference name for " << name;
    EXPECT_EQ(nn::ReferenceNameCandidates(ref).empty(), false) << ref;
    const at::Tensor v = t.is_floating_point() ? torch::randn(t.sizes(), t.options())
                                               : torch::randint(0, 100, t.sizes(), t.options());
    values[name] = v;
    dict.insert("module." + ref, v);
    if (!pvn3d && ref.starts_with("cnn_up_stages.2.0.")) dict.insert("module.cnn_up_stages.3.1." + ref.substr(18), v);
  }
  return dict;
}

void WriteDict(const std::string& path, const c10::Dict<std::string, at::Tensor>& dict) {
  const std::vector<char> bytes = torch::pickle_save(c10::IValue(dict));
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

TEST(ReferenceImport, Ffb6dAndPvn3dStateDictsImportEveryTensor) {
  for (const std::string name : {"ffb6d-tiny.yaml", "pvn3d-tiny.yaml"}) {
    const bool pvn3d = name.starts_with("pvn3d");
    auto net = MakeNet(NetConfig(name));
    ASSERT_NE(net, nullptr);
    std::map<std::string, at::Tensor> values;
    const std::string path = TempPath("reference.pth");
    WriteDict(path, ReferenceDict(*net, pvn3d, values));
    auto report = net->ImportReferenceStateDict(path);
    ASSERT_TRUE(report.ok()) << name << ": " << report.status().message();
    EXPECT_TRUE(report->complete()) << report->Summary();
    EXPECT_EQ(report->loaded.size(), values.size()) << name;
    const auto after = net->NamedTensors();
    for (const auto& [ours, v] : values) EXPECT_TRUE(at::equal(after.at(ours), v)) << name << ": " << ours;
    std::filesystem::remove(path);
  }
}

TEST(ReferenceImport, FusionListNamesMapToTheNetworkThatHasThem) {
  // The same reference name means DFTr's wrapper at ds3 or FFB6D's module at ds0.
  EXPECT_EQ(nn::ReferenceNameMap("ds_fuse_r2p_pre_layers.0.normlayer.bn.weight"), "fusion.ds3.rgb_pre.bn.weight");
  EXPECT_EQ(nn::ReferenceNameCandidates("ds_fuse_r2p_pre_layers.0.normlayer.bn.weight"),
            (std::vector<std::string>{"fusion.ds3.rgb_pre.bn.weight", "fusion.ds0.r2p_pre.bn.weight"}));
  EXPECT_EQ(nn::ReferenceNameCandidates("up_fuse_p2r_fuse_layers.2.conv.weight"),
            (std::vector<std::string>{"fusion.up2.p2r_fuse.conv.weight"}));
  EXPECT_EQ(nn::ReferenceNameMap("pointnet2.SA_modules.1.mlps.0.layer2.normlayer.bn.running_var"),
            "point_backbone.SA_modules.1.mlps.0.layer2.bn.running_var");
  EXPECT_EQ(nn::ReferenceNameMap("KpOF_layer.2.normlayer.bn.weight"), "head.kp_ofst_layer.7.weight");
  EXPECT_EQ(nn::ReferenceNameMap("KpOf_layer.2.normlayer.bn.weight"), "");  // PVN3D spells it KpOF
  EXPECT_EQ(nn::ReferenceNameMap("rgbd_feat.conv4.bias"), "final_fusion.conv4.bias");
  EXPECT_TRUE(nn::ReferenceNameCandidates("ds_fuse_r2p_pre_layers.x.conv.weight").empty());
}

TEST(ReferenceImport, MissingUnexpectedAndMismatchedFfb6dTensorsAreNamed) {
  auto net = MakeNet(NetConfig("ffb6d-tiny.yaml"));
  ASSERT_NE(net, nullptr);
  std::map<std::string, at::Tensor> values;
  c10::Dict<std::string, at::Tensor> dict = ReferenceDict(*net, false, values);
  EXPECT_EQ(dict.erase("module.up_fuse_r2p_fuse_layers.1.conv.weight"), 1u);                          // missing
  dict.insert("module.ds_fuse_p2r_pre_layers.9.conv.weight", torch::zeros({3}));                     // unexpected
  dict.insert_or_assign("module.ds_fuse_p2r_fuse_layers.2.normlayer.bn.bias", torch::zeros({5}));    // wrong shape
  const std::string path = TempPath("reference_bad.pth");
  WriteDict(path, dict);
  auto partial = net->ImportReferenceStateDict(path, /*allow_partial=*/true);
  ASSERT_TRUE(partial.ok()) << partial.status().message();
  EXPECT_EQ(partial->missing,
            (std::vector<std::string>{"fusion.ds2.p2r_fuse.bn.bias", "fusion.up1.r2p_fuse.conv.weight"}));
  ASSERT_EQ(partial->unexpected.size(), 1u);
  EXPECT_NE(partial->unexpected[0].find("ds_fuse_p2r_pre_layers.9.conv.weight"), std::string::npos);
  ASSERT_EQ(partial->mismatched.size(), 1u);
  EXPECT_NE(partial->mismatched[0].find("ds_fuse_p2r_fuse_layers.2.normlayer.bn.bias"), std::string::npos);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace posevote
