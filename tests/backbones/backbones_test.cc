// backbone/resnet34_psp and backbone/randla: shapes at every stage (tiny and full config),
// gradients to every parameter, seeded determinism, hand computations of the RandLA building
// blocks and of the shared `final`, parameter counts, errors, and creation through the real
// plugin loader.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/core.hpp>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "backbones/randla.h"
#include "backbones/register.h"
#include "backbones/resnet34_psp.h"
#include "posevote/geometry/pyramid.h"
#include "posevote/nn/input.h"
#include "posevote/pipeline/types.h"
#include "posevote/plugin/loader.h"

namespace posevote::backbones {
namespace {

using nn::FeatureExtractor;
using nn::NetworkInput;
using nn::StageShape;

// A random frame of H×W pixels with N points at distinct pixels, their colours, random unit
// normals and the real kNN pyramid (16-NN, ratio 4), through nn::BuildNetworkInput.
NetworkInput MakeInput(int height, int width, int num_points, int levels, unsigned seed, int batch = 1) {
  std::vector<pipeline::Observation> observations(static_cast<std::size_t>(batch));
  std::vector<cv::Mat> images;
  std::vector<const pipeline::Observation*> pointers;
  for (int b = 0; b < batch; ++b) {
    std::mt19937 rng(seed + 97u * static_cast<unsigned>(b));
    std::uniform_real_distribution<float> depth(0.4f, 1.6f);
    std::normal_distribution<float> gauss(0.f, 1.f);
    cv::Mat rgb(height, width, CV_8UC3);
    cv::randu(rgb, cv::Scalar::all(0), cv::Scalar::all(256));
    pipeline::Observation& obs = observations[b];
    obs.width = width;
    obs.height = height;
    std::vector<int> pixels(static_cast<std::size_t>(height) * width);
    for (std::size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<int>(i);
    std::shuffle(pixels.begin(), pixels.end(), rng);
    obs.points.resize(num_points, 3);
    obs.normals.resize(num_points, 3);
    obs.colors.resize(num_points, 3);
    obs.pixel_index.resize(num_points);
    for (int i = 0; i < num_points; ++i) {
      const int p = pixels[i], r = p / width, c = p % width;
      const float z = depth(rng);
      obs.points.row(i) << (c - width / 2.f) * z / 500.f, (r - height / 2.f) * z / 500.f, z;
      Eigen::Vector3f n(gauss(rng), gauss(rng), gauss(rng));
      obs.normals.row(i) = n.normalized().transpose();
      const cv::Vec3b color = rgb.at<cv::Vec3b>(r, c);
      obs.colors.row(i) << color[0], color[1], color[2];
      obs.pixel_index(i) = p;
    }
    geometry::PyramidOptions options;
    options.num_levels = levels;
    options.encoder_strides.assign(static_cast<std::size_t>(levels), 8);
    options.decoder_strides.clear();
    obs.pyramid = geometry::BuildPointPyramid(obs.points, options, cv::Mat(), 2).value();
    images.push_back(rgb);
  }
  for (const auto& obs : observations) pointers.push_back(&obs);
  return nn::BuildNetworkInput(pointers, images).value();
}

// Runs Begin and every stage, returning the features after each stage by name.
std::map<std::string, torch::Tensor> RunAll(FeatureExtractor& backbone, const NetworkInput& input) {
  std::map<std::string, torch::Tensor> out;
  FeatureExtractor::State state = backbone.Begin(input).value();
  for (const StageShape& stage : backbone.Stages()) {
    const util::Status ran = backbone.RunStage(stage.stage, input, state);
    EXPECT_TRUE(ran.ok()) << ran.ToString();
    out[stage.stage] = state.features;
  }
  return out;
}

std::vector<std::string> StageNames(const FeatureExtractor& backbone) {
  std::vector<std::string> names;
  for (const StageShape& s : backbone.Stages()) names.push_back(s.stage);
  return names;
}

const std::vector<std::string> kStageNames = {"ds0", "ds1", "ds2", "ds3", "up0", "up1", "up2", "up3"};

// Each stage's output has the shape Stages() reports, and Stages() is `expected` (C, H, W or C, N).
void ExpectImageStages(FeatureExtractor& backbone, const NetworkInput& input,
                       const std::vector<std::vector<int64_t>>& expected) {
  ASSERT_EQ(StageNames(backbone), kStageNames);
  const auto outputs = RunAll(backbone, input);
  const std::vector<StageShape> stages = backbone.Stages();
  const int64_t batch = input.rgb.size(0);
  for (std::size_t s = 0; s < stages.size(); ++s) {
    const StageShape& shape = stages[s];
    EXPECT_EQ((std::vector<int64_t>{shape.image_channels, shape.image_height, shape.image_width}), expected[s])
        << shape.stage;
    EXPECT_EQ(shape.point_channels, 0);
    EXPECT_EQ(outputs.at(shape.stage).sizes(),
              (std::vector<int64_t>{batch, shape.image_channels, shape.image_height, shape.image_width}))
        << shape.stage;
  }
}

void ExpectPointStages(FeatureExtractor& backbone, const NetworkInput& input,
                       const std::vector<std::vector<int64_t>>& expected) {
  const auto outputs = RunAll(backbone, input);
  const std::vector<StageShape> stages = backbone.Stages();
  ASSERT_EQ(stages.size(), expected.size());
  const int64_t batch = input.cloud.size(0);
  for (std::size_t s = 0; s < stages.size(); ++s) {
    const StageShape& shape = stages[s];
    EXPECT_EQ((std::vector<int64_t>{shape.point_channels, shape.num_points}), expected[s]) << shape.stage;
    EXPECT_EQ(shape.image_channels, 0);
    EXPECT_EQ(outputs.at(shape.stage).sizes(), (std::vector<int64_t>{batch, shape.point_channels, shape.num_points}))
        << shape.stage;
  }
}

ResNet34PspOptions ImageOptions(double width) {
  ResNet34PspOptions o;
  o.width = width;
  return o;
}

RandlaOptions PointOptions(double width, int levels = 4) {
  RandlaOptions o;
  o.width = width;
  o.levels = levels;
  return o;
}

// ---------------------------------------------------------------------------------------------
// Shapes

TEST(ResNet34Psp, TinyStageShapes) {
  torch::manual_seed(1);
  ResNet34PspBackbone backbone(ImageOptions(0.25));
  ASSERT_TRUE(backbone.Bind(120, 160, 2048).ok());
  EXPECT_TRUE(backbone.is_image());
  const NetworkInput input = MakeInput(120, 160, 2048, 4, 1, /*batch=*/2);
  backbone.module()->train();  // training mode, batch 2: dropout and batch statistics active
  ExpectImageStages(backbone, input,
                    {{16, 30, 40},
                     {32, 15, 20},
                     {128, 15, 20},
                     {256, 15, 20},
                     {64, 30, 40},
                     {16, 60, 80},
                     {16, 60, 80},
                     {16, 120, 160}});
}

// The reference table (docs/references.md §1.2) at 480×640: one forward in eval mode.
TEST(ResNet34Psp, FullStageShapes) {
  torch::manual_seed(2);
  ResNet34PspBackbone backbone(ImageOptions(1.0));
  ASSERT_TRUE(backbone.Bind(480, 640, 12800).ok());
  backbone.module()->eval();
  torch::NoGradGuard no_grad;
  NetworkInput input;
  input.rgb = torch::rand({1, 3, 480, 640}) * 255;
  ExpectImageStages(backbone, input,
                    {{64, 120, 160},
                     {128, 60, 80},
                     {512, 60, 80},
                     {1024, 60, 80},
                     {256, 120, 160},
                     {64, 240, 320},
                     {64, 240, 320},
                     {64, 480, 640}});
}

TEST(Randla, TinyStageShapes) {
  torch::manual_seed(3);
  RandlaBackbone backbone(PointOptions(0.25));
  ASSERT_TRUE(backbone.Bind(120, 160, 2048).ok());
  EXPECT_FALSE(backbone.is_image());
  EXPECT_EQ(StageNames(backbone), kStageNames);
  const NetworkInput input = MakeInput(120, 160, 2048, 4, 2, /*batch=*/2);
  ASSERT_TRUE(backbone.CheckInput(input).ok()) << backbone.CheckInput(input).ToString();
  backbone.module()->train();
  ExpectPointStages(backbone, input,
                    {{16, 512}, {32, 128}, {64, 32}, {128, 8}, {64, 32}, {32, 128}, {16, 512}, {16, 2048}});
}

TEST(Randla, FullStageShapes) {
  torch::manual_seed(4);
  RandlaBackbone backbone(PointOptions(1.0));
  ASSERT_TRUE(backbone.Bind(480, 640, 12800).ok());
  const NetworkInput input = MakeInput(480, 640, 12800, 4, 3);
  backbone.module()->eval();
  torch::NoGradGuard no_grad;
  ExpectPointStages(backbone, input,
                    {{64, 3200}, {128, 800}, {256, 200}, {512, 50}, {256, 200}, {128, 800}, {64, 3200}, {64, 12800}});
}

// Another level count: the stage list follows `levels`.
TEST(Randla, ThreeLevels) {
  torch::manual_seed(5);
  RandlaBackbone backbone(PointOptions(0.25, 3));
  ASSERT_TRUE(backbone.Bind(120, 160, 1024).ok());
  EXPECT_EQ(StageNames(backbone), (std::vector<std::string>{"ds0", "ds1", "ds2", "up0", "up1", "up2"}));
  const NetworkInput input = MakeInput(120, 160, 1024, 3, 4);
  backbone.module()->eval();
  torch::NoGradGuard no_grad;
  ExpectPointStages(backbone, input, {{16, 256}, {32, 64}, {64, 16}, {32, 64}, {16, 256}, {16, 1024}});
}

// ---------------------------------------------------------------------------------------------
// Gradients and determinism

// backward of a random projection of the last stage reaches every parameter.
void ExpectGradientsEverywhere(FeatureExtractor& backbone, const NetworkInput& input) {
  backbone.module()->train();
  const auto outputs = RunAll(backbone, input);
  const torch::Tensor last = outputs.at(backbone.Stages().back().stage);
  torch::Tensor weights = torch::randn(last.sizes());
  (last * weights).sum().backward();
  int count = 0;
  for (const auto& p : backbone.module()->named_parameters()) {
    ++count;
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_GT(p.value().grad().abs().max().item<float>(), 0.f) << p.key();
  }
  EXPECT_GT(count, 20);
}

TEST(ResNet34Psp, GradientsReachEveryParameter) {
  torch::manual_seed(6);
  ResNet34PspBackbone backbone(ImageOptions(0.25));
  ASSERT_TRUE(backbone.Bind(64, 80, 256).ok());
  NetworkInput input;
  input.rgb = torch::rand({2, 3, 64, 80}) * 255;
  ExpectGradientsEverywhere(backbone, input);
}

TEST(Randla, GradientsReachEveryParameter) {
  torch::manual_seed(7);
  RandlaBackbone backbone(PointOptions(0.25));
  ASSERT_TRUE(backbone.Bind(120, 160, 2048).ok());
  ExpectGradientsEverywhere(backbone, MakeInput(120, 160, 2048, 4, 5));
}

// Two builds and forwards in training mode (dropout draws from torch's generator) under the same
// seed are identical; another seed differs.
template <typename Backbone, typename Options>
torch::Tensor SeededForward(const Options& options, uint64_t seed, const NetworkInput& input, int h, int w, int n) {
  torch::manual_seed(seed);
  Backbone backbone(options);
  PV_CHECK(backbone.Bind(h, w, n).ok());
  backbone.module()->train();
  return RunAll(backbone, input).at(backbone.Stages().back().stage);
}

TEST(ResNet34Psp, SameSeedSameOutput) {
  NetworkInput input;
  torch::manual_seed(0);
  input.rgb = torch::rand({1, 3, 64, 80}) * 255;
  const auto a = SeededForward<ResNet34PspBackbone>(ImageOptions(0.25), 11, input, 64, 80, 0);
  const auto b = SeededForward<ResNet34PspBackbone>(ImageOptions(0.25), 11, input, 64, 80, 0);
  const auto c = SeededForward<ResNet34PspBackbone>(ImageOptions(0.25), 12, input, 64, 80, 0);
  EXPECT_TRUE(torch::equal(a, b));
  EXPECT_FALSE(torch::equal(a, c));
}

TEST(Randla, SameSeedSameOutput) {
  const NetworkInput input = MakeInput(120, 160, 2048, 4, 6);
  const auto a = SeededForward<RandlaBackbone>(PointOptions(0.25), 21, input, 120, 160, 2048);
  const auto b = SeededForward<RandlaBackbone>(PointOptions(0.25), 21, input, 120, 160, 2048);
  const auto c = SeededForward<RandlaBackbone>(PointOptions(0.25), 22, input, 120, 160, 2048);
  EXPECT_TRUE(torch::equal(a, b));
  EXPECT_FALSE(torch::equal(a, c));
}

// color_scale s multiplies the cloud's colour rows before fc0: the same weights on the original
// input give what scale 1 gives on a cloud whose colours were multiplied by s, and the input itself
// is left as it was.
TEST(Randla, ColorScaleMultipliesTheColourRowsOnly) {
  const NetworkInput input = MakeInput(120, 160, 2048, 4, 8);
  const at::Tensor original = input.cloud.clone();
  NetworkInput scaled = input;
  scaled.cloud = input.cloud.clone();
  scaled.cloud.narrow(1, 3, 3).div_(255.0);
  RandlaOptions with_option = PointOptions(0.25);
  with_option.color_scale = 1.0 / 255.0;
  const auto a = SeededForward<RandlaBackbone>(with_option, 23, input, 120, 160, 2048);
  const auto b = SeededForward<RandlaBackbone>(PointOptions(0.25), 23, scaled, 120, 160, 2048);
  const auto c = SeededForward<RandlaBackbone>(PointOptions(0.25), 23, input, 120, 160, 2048);
  EXPECT_TRUE(torch::allclose(a, b, 1e-4, 1e-5)) << (a - b).abs().max().item<float>();
  EXPECT_FALSE(torch::allclose(a, c, 1e-3, 1e-3));
  EXPECT_TRUE(torch::equal(input.cloud, original));
}

// ---------------------------------------------------------------------------------------------
// Hand computations

// LocSE on 1 batch, 4 points, 3 neighbours: [‖Δ‖, Δ, xyz_i, xyz_j] with Δ = xyz_i − xyz_j.
TEST(RandlaBlocks, RelativePositionEncodingByHand) {
  const float pts[4][3] = {{0.f, 0.f, 1.f}, {0.1f, 0.f, 1.f}, {0.f, 0.2f, 1.1f}, {0.3f, -0.1f, 0.9f}};
  const int64_t nbr[4][3] = {{0, 1, 2}, {1, 0, 3}, {2, 0, 1}, {3, 1, 2}};
  torch::Tensor xyz = torch::empty({1, 4, 3});
  torch::Tensor neighbours = torch::empty({1, 4, 3}, torch::kLong);
  for (int i = 0; i < 4; ++i) {
    for (int d = 0; d < 3; ++d) {
      xyz[0][i][d] = pts[i][d];
      neighbours[0][i][d] = nbr[i][d];
    }
  }
  const torch::Tensor encoding = RelativePositionEncoding(xyz, neighbours);
  ASSERT_EQ(encoding.sizes(), (std::vector<int64_t>{1, 10, 4, 3}));
  const auto e = encoding.accessor<float, 4>();
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 3; ++j) {
      const float* pi = pts[i];
      const float* pj = pts[nbr[i][j]];
      const float delta[3] = {pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]};
      EXPECT_NEAR(e[0][0][i][j], std::sqrt(delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]), 1e-6);
      for (int d = 0; d < 3; ++d) {
        EXPECT_FLOAT_EQ(e[0][1 + d][i][j], delta[d]);
        EXPECT_FLOAT_EQ(e[0][4 + d][i][j], pi[d]);
        EXPECT_FLOAT_EQ(e[0][7 + d][i][j], pj[d]);
      }
    }
  }
}

// Attentive pooling: per channel c and point n, a = softmax_j(Σ_c' W_cc' f_c'nj), agg = Σ_j a_j
// f_cnj, then conv (no bias) + BN (eval: running statistics, eps 1e-6) + LeakyReLU(0.2); BN set
// to non-trivial statistics so that its use is checked too.
TEST(RandlaBlocks, AttentivePoolingByHand) {
  torch::manual_seed(8);
  constexpr int C = 4, O = 3, N = 2, K = 5;
  AttentivePooling pool(C, O);
  {
    torch::NoGradGuard no_grad;
    pool->mlp->bn->running_mean.copy_(torch::randn({O}));
    pool->mlp->bn->running_var.copy_(torch::rand({O}) + 0.5);
    pool->mlp->bn->weight.copy_(torch::randn({O}));
    pool->mlp->bn->bias.copy_(torch::randn({O}));
  }
  pool->eval();
  // RandLA's pytorch_utils BatchNorm, not torch's defaults.
  EXPECT_EQ(pool->mlp->bn->options.eps(), 1e-6);
  EXPECT_EQ(pool->mlp->bn->options.momentum().value(), 0.99);
  const torch::Tensor f = torch::randn({1, C, N, K});
  const torch::Tensor out = pool->forward(f);
  ASSERT_EQ(out.sizes(), (std::vector<int64_t>{1, O, N, 1}));
  const auto fa = f.accessor<float, 4>();
  const auto w_fc = pool->fc->weight.accessor<float, 4>();
  const auto w_mlp = pool->mlp->conv->weight.accessor<float, 4>();
  const auto& bn = pool->mlp->bn;
  int negatives = 0;
  for (int n = 0; n < N; ++n) {
    double agg[C];
    for (int c = 0; c < C; ++c) {
      double score[K], total = 0;
      for (int j = 0; j < K; ++j) {
        score[j] = 0;
        for (int c2 = 0; c2 < C; ++c2) score[j] += w_fc[c][c2][0][0] * fa[0][c2][n][j];
      }
      const double top = *std::max_element(score, score + K);
      for (int j = 0; j < K; ++j) total += std::exp(score[j] - top);
      agg[c] = 0;
      for (int j = 0; j < K; ++j) agg[c] += fa[0][c][n][j] * std::exp(score[j] - top) / total;
    }
    for (int o = 0; o < O; ++o) {
      double y = 0;
      for (int c = 0; c < C; ++c) y += w_mlp[o][c][0][0] * agg[c];
      y = (y - bn->running_mean[o].item<double>()) / std::sqrt(bn->running_var[o].item<double>() + 1e-6) *
              bn->weight[o].item<double>() +
          bn->bias[o].item<double>();
      EXPECT_NEAR(out[0][o][n][0].item<double>(), y > 0 ? y : 0.2 * y, 1e-5) << o << "," << n;
      negatives += y < 0;
    }
  }
  EXPECT_GT(negatives, 0);  // the LeakyReLU's negative side was exercised
}

// Pooling takes the max over each kept point's neighbour row; interpolation copies the nearest.
TEST(RandlaBlocks, MaxPoolAndNearestInterpolationByHand) {
  const torch::Tensor features = torch::tensor({1.f, 5.f, -2.f, 3.f, 0.f, 7.f, 2.f, 2.f}).reshape({1, 2, 4});
  const torch::Tensor pool = torch::tensor({0, 2, 3, 1, 2, 2}, torch::kLong).reshape({1, 2, 3});
  const torch::Tensor pooled = MaxPoolNeighbours(features, pool);
  // channel 0 = [1, 5, -2, 3]: rows {0,2,3} → 3, {1,2,2} → 5; channel 1 = [0, 7, 2, 2]: → 2, 7.
  EXPECT_TRUE(torch::equal(pooled, torch::tensor({3.f, 5.f, 2.f, 7.f}).reshape({1, 2, 2})));
  const torch::Tensor interp = torch::tensor({1, 0, 1}, torch::kLong).reshape({1, 3, 1});
  const torch::Tensor up = NearestInterpolation(pooled, interp);
  EXPECT_TRUE(torch::equal(up, torch::tensor({5.f, 3.f, 5.f, 7.f, 2.f, 7.f}).reshape({1, 2, 3})));
}

// `final` is one parameter set applied at up2 and again after up_3 at up3.
TEST(ResNet34Psp, FinalIsOneModuleUsedTwice) {
  torch::manual_seed(9);
  ResNet34PspBackbone backbone(ImageOptions(0.25));
  ASSERT_TRUE(backbone.Bind(64, 80, 0).ok());
  const auto module = backbone.module();
  module->eval();
  std::set<std::string> final_params;
  for (const auto& p : module->named_parameters()) {
    if (p.key().rfind("final", 0) == 0) final_params.insert(p.key());
  }
  EXPECT_EQ(final_params, (std::set<std::string>{"final.0.bias", "final.0.weight"}));
  const auto params = module->named_parameters();
  const torch::Tensor w = params["final.0.weight"];
  const torch::Tensor b = params["final.0.bias"];
  torch::NoGradGuard no_grad;
  NetworkInput input;
  input.rgb = torch::rand({1, 3, 64, 80}) * 255;
  FeatureExtractor::State state = backbone.Begin(input).value();
  std::map<std::string, torch::Tensor> out;
  for (const std::string& stage : kStageNames) {
    ASSERT_TRUE(backbone.RunStage(stage, input, state).ok()) << stage;
    out[stage] = state.features;
  }
  const torch::Tensor up2 = torch::log_softmax(torch::conv2d(out["up1"], w, b), 1);
  EXPECT_TRUE(torch::allclose(out["up2"], up2, 1e-5, 1e-6));
  auto up_3 = module->named_children()["up_3"];
  const torch::Tensor up3 = torch::log_softmax(
      torch::conv2d(up_3->named_children()["conv"]->as<torch::nn::Sequential>()->forward(up2), w, b), 1);
  EXPECT_TRUE(torch::allclose(out["up3"], up3, 1e-5, 1e-6));
  // LogSoftmax over channels: each pixel's probabilities sum to 1.
  EXPECT_TRUE(torch::allclose(out["up3"].exp().sum(1), torch::ones({1, 64, 80}), 1e-5, 1e-5));
}

int64_t CountParameters(const torch::nn::Module& module, const std::string& prefix = "") {
  int64_t count = 0;
  for (const auto& p : module.named_parameters()) {
    if (p.key().rfind(prefix, 0) == 0) count += p.value().numel();
  }
  return count;
}

// The ResNet34 trunk has torchvision's resnet34 count without its fc (21 797 672 − 513 000).
TEST(ResNet34Psp, ParameterCounts) {
  ResNet34PspBackbone backbone(ImageOptions(1.0));
  ASSERT_TRUE(backbone.Bind(480, 640, 12800).ok());
  EXPECT_EQ(CountParameters(*backbone.module(), "feats."), 21284672);
  // PSP: 4 priors 512² + bottleneck 2560·1024 + 1024; up_1: 1024·256·9 + 256 + 2·256 + 1; up_2:
  // 256·64·9 + 64 + 128 + 1; up_3: 64·64·9 + 64 + 128 + 1; final: 64·64 + 64.
  const int64_t psp = 4 * 512 * 512 + 2560 * 1024 + 1024;
  const int64_t up = (1024 * 256 * 9 + 256 + 512 + 1) + (256 * 64 * 9 + 64 + 128 + 1) + (64 * 64 * 9 + 64 + 128 + 1);
  EXPECT_EQ(CountParameters(*backbone.module(), "psp."), psp);
  EXPECT_EQ(CountParameters(*backbone.module()), 21284672 + psp + up + 64 * 64 + 64);
}

// RandLA-Net at width 1 and 0.25, counted from the block structure: SharedMlp(i, o) = i·o + 2o
// (conv without bias, BN), attentive pooling(i, o) = i² + SharedMlp(i, o).
int64_t RandlaCount(int fc0, const std::vector<int64_t>& d) {
  auto mlp = [](int64_t i, int64_t o) { return i * o + 2 * o; };
  auto att = [&](int64_t i, int64_t o) { return i * i + mlp(i, o); };
  int64_t total = mlp(9, fc0);
  int64_t d_in = fc0;
  for (int64_t dl : d) {
    total += mlp(d_in, dl / 2) + mlp(10, dl / 2) + att(dl, dl / 2) + mlp(dl / 2, dl / 2) + att(dl, dl) +
             mlp(dl, 2 * dl) + mlp(d_in, 2 * dl);
    d_in = 2 * dl;
  }
  const std::vector<int64_t> skips = {2 * d[2], 2 * d[1], 2 * d[0], 2 * d[0]};
  for (int64_t skip : skips) {
    total += mlp(d_in + skip, skip);
    d_in = skip;
  }
  return total;
}

TEST(Randla, ParameterCounts) {
  RandlaBackbone full(PointOptions(1.0));
  ASSERT_TRUE(full.Bind(480, 640, 12800).ok());
  EXPECT_EQ(CountParameters(*full.module()), RandlaCount(8, {32, 64, 128, 256}));
  EXPECT_EQ(CountParameters(*full.module()), 992632);
  RandlaBackbone tiny(PointOptions(0.25));
  ASSERT_TRUE(tiny.Bind(120, 160, 2048).ok());
  EXPECT_EQ(CountParameters(*tiny.module()), RandlaCount(2, {8, 16, 32, 64}));
}

// ---------------------------------------------------------------------------------------------
// Errors

TEST(ResNet34Psp, BindRefusesWhatCannotBeBuilt) {
  ResNet34PspBackbone narrow(ImageOptions(0.01));
  const util::Status status = narrow.Bind(120, 160, 0);
  EXPECT_EQ(status.code(), util::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("width 0.01"), std::string::npos) << status.ToString();
  EXPECT_EQ(narrow.module(), nullptr);
  ResNet34PspBackbone backbone(ImageOptions(0.25));
  const util::Status odd = backbone.Bind(100, 160, 0);
  EXPECT_NE(odd.message().find("height 100 is not a positive multiple of 8"), std::string::npos) << odd.ToString();
  ASSERT_TRUE(backbone.Bind(120, 160, 0).ok());
  NetworkInput input;
  input.rgb = torch::rand({1, 3, 128, 160});
  const util::Status wrong = backbone.CheckInput(input);
  EXPECT_NE(wrong.message().find("expected B×3×120×160 float"), std::string::npos) << wrong.ToString();
  // Begin runs CheckInput first and returns its Status (no exception, no torch error).
  const auto begun = backbone.Begin(input);
  ASSERT_FALSE(begun.ok());
  EXPECT_EQ(begun.status().ToString(), wrong.ToString());
}

TEST(Randla, LevelsAndNeighboursMustMatchThePyramid) {
  const NetworkInput three = MakeInput(120, 160, 2048, 3, 7);
  RandlaBackbone four(PointOptions(0.25, 4));
  ASSERT_TRUE(four.Bind(120, 160, 2048).ok());
  const util::Status levels = four.CheckInput(three);
  EXPECT_EQ(levels.code(), util::StatusCode::kInvalidArgument);
  EXPECT_NE(levels.message().find("params levels is 4 but the input pyramid has 3 levels"), std::string::npos)
      << levels.ToString();
  const auto begun = four.Begin(three);
  ASSERT_FALSE(begun.ok());
  EXPECT_EQ(begun.status().ToString(), levels.ToString());

  RandlaOptions eight = PointOptions(0.25, 3);
  eight.neighbours = 8;
  RandlaBackbone backbone(eight);
  ASSERT_TRUE(backbone.Bind(120, 160, 2048).ok());
  const util::Status neighbours = backbone.CheckInput(three);
  EXPECT_NE(neighbours.message().find("params neighbours is 8 but the input pyramid's neighbours[0] has 16"),
            std::string::npos)
      << neighbours.ToString();

  RandlaBackbone other_size(PointOptions(0.25, 3));
  ASSERT_TRUE(other_size.Bind(120, 160, 4096).ok());
  EXPECT_NE(other_size.CheckInput(three).message().find("input cloud is [1, 9, 2048]"), std::string::npos)
      << other_size.CheckInput(three).ToString();
}

TEST(Randla, BindRefusesTooFewPointsAndTooNarrowWidths) {
  RandlaBackbone deep(PointOptions(0.25, 5));
  const util::Status few = deep.Bind(120, 160, 2048);  // 2048, 512, 128, 32, 8: level 4 has 8 < 16
  EXPECT_NE(few.message().find("leave level 4 with 8 points, fewer than neighbours 16"), std::string::npos)
      << few.ToString();
  RandlaBackbone narrow(PointOptions(0.01));
  const util::Status width = narrow.Bind(120, 160, 2048);
  EXPECT_NE(width.message().find("width 0.01 makes fc0 0 channels"), std::string::npos) << width.ToString();
}

// ---------------------------------------------------------------------------------------------
// Registration and the real plugin library

TEST(BackbonePlugins, RegisterBothKeysWithDocumentedParams) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterBackbonePlugins(registry).ok());
  EXPECT_EQ(registry.Keys("backbone"), (std::vector<std::string>{"backbone/pointnet2", "backbone/randla", "backbone/resnet34_psp"}));
  for (const plugin::PluginInfo* info : registry.List()) {
    EXPECT_FALSE(info->description.empty());
    for (const config::ParamSpec& spec : info->schema->specs()) EXPECT_FALSE(spec.help.empty()) << spec.name;
  }
  EXPECT_EQ(ResNet34PspSchema().schema().Names(),
            (std::vector<std::string>{"width", "psp_sizes", "psp_dropout", "up_dropout", "final"}));
  EXPECT_EQ(RandlaSchema().schema().Names(),
            (std::vector<std::string>{"width", "levels", "neighbours", "sub_sampling_ratio", "color_scale"}));
  EXPECT_EQ(RegisterBackbonePlugins(registry).code(), util::StatusCode::kAlreadyExists);
}

// dlopen of the built libposevote_backbones.so; the registry creates both backbones from params
// and they run a tiny frame through the core interface.
TEST(BackbonePlugins, CreatedThroughTheRealPluginLoader) {
  const std::string path = std::string(POSEVOTE_BUILD_PLUGIN_DIR) + "/libposevote_backbones.so";
  plugin::Registry registry;
  plugin::Loader loader;
  ASSERT_TRUE(loader.LoadLibrary(path, registry).ok()) << loader.LoadLibrary(path, registry).ToString();
  const plugin::PluginInfo* info = registry.Find("backbone/resnet34_psp");
  ASSERT_NE(info, nullptr);
  EXPECT_EQ(info->library, path);

  config::ConfigNode params = ResNet34PspSchema().DefaultsNode();
  params.Set("width", config::ConfigNode::Scalar("0.25"));
  auto image = registry.Create<FeatureExtractor>("backbone/resnet34_psp", params);
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  EXPECT_EQ((*image)->key(), "backbone/resnet34_psp");
  ASSERT_TRUE((*image)->Bind(120, 160, 2048).ok());
  EXPECT_EQ((*image)->Stages().back().image_channels, 16);

  config::ConfigNode point_params = RandlaSchema().DefaultsNode();
  point_params.Set("width", config::ConfigNode::Scalar("0.25"));
  auto points = registry.Create<FeatureExtractor>("backbone/randla", point_params);
  ASSERT_TRUE(points.ok()) << points.status().ToString();
  ASSERT_TRUE((*points)->Bind(120, 160, 2048).ok());

  const NetworkInput input = MakeInput(120, 160, 2048, 4, 8);
  (*image)->module()->eval();
  (*points)->module()->eval();
  torch::NoGradGuard no_grad;
  const auto rgb = RunAll(**image, input);
  const auto pts = RunAll(**points, input);
  EXPECT_EQ(rgb.at("up3").sizes(), (std::vector<int64_t>{1, 16, 120, 160}));
  EXPECT_EQ(pts.at("up3").sizes(), (std::vector<int64_t>{1, 16, 2048}));

  // A torch error inside the library's torch ops (features of 5 channels where ds0's convs take
  // 16) stops at the plugin boundary as a Status naming the key and the stage, not an exception.
  FeatureExtractor::State bad{torch::rand({1, 5, 15, 20}), {}};
  const util::Status torch_error = (*image)->RunStage("ds0", input, bad);
  EXPECT_EQ(torch_error.code(), util::StatusCode::kInternal);
  EXPECT_EQ(torch_error.message().rfind("backbone/resnet34_psp at stage 'ds0': torch error: ", 0), 0u)
      << torch_error.ToString();
  EXPECT_EQ(torch_error.message().find("Exception raised from"), std::string::npos) << "backtrace left in";
  // A stage it does not have: its own kInvalidArgument.
  EXPECT_EQ((*image)->RunStage("ds9", input, bad).code(), util::StatusCode::kInvalidArgument);
  EXPECT_TRUE(torch::isfinite(pts.at("up3")).all().item<bool>());
}

}  // namespace
}  // namespace posevote::backbones
