// fusion/ffb6d and backbone/pointnet2 (issue 6) against independent computations: the fusion
// exchange against per-element loops, furthest point sampling / ball query / 3-NN against brute
// force, the PointNet++ stage shapes at tiny and paper sizes, set abstraction and feature
// propagation against loops, gradients and seeding.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "backbones/pointnet2.h"
#include "backbones/pointnet2_grouping.h"
#include "fusion/ffb6d.h"

#include "../fusion/stage_shape.h"

namespace posevote {
namespace {

using nn_test::Stage;

// The exchange of ffb6d.h written with explicit loops over batch, points and pixels, using the
// module's own four layers (so only the gathers, the max-pool and the concatenation order are
// recomputed independently).
std::pair<at::Tensor, at::Tensor> LoopFusion(fusion::Ffb6dFusionModule& module, const at::Tensor& image,
                                             const at::Tensor& points, const at::Tensor& r2p, const at::Tensor& p2r) {
  auto children = module->named_children();
  auto layer = [&](const char* name, const at::Tensor& x) {
    return children[name]->as<fusion::ConvBnReluImpl>()->forward(x);
  };
  const int64_t b = image.size(0), cr = image.size(1), h = image.size(2), w = image.size(3);
  const int64_t cp = points.size(1), np = points.size(2), k = r2p.size(2);
  const at::Tensor pre = layer("p2r_pre", points.unsqueeze(3)).squeeze(3);  // B×C_r×N_p
  at::Tensor map = torch::zeros({b, cr, h * w});
  at::Tensor pooled = torch::full({b, cr, np}, -std::numeric_limits<float>::infinity());
  const at::Tensor flat = image.reshape({b, cr, h * w});
  for (int64_t bi = 0; bi < b; ++bi) {
    for (int64_t p = 0; p < h * w; ++p) map[bi].select(1, p).copy_(pre[bi].select(1, p2r[bi][p][0].item<int64_t>()));
    for (int64_t i = 0; i < np; ++i) {
      for (int64_t j = 0; j < k; ++j) {
        pooled[bi].select(1, i).copy_(torch::maximum(pooled[bi].select(1, i), flat[bi].select(1, r2p[bi][i][j].item<int64_t>())));
      }
    }
  }
  const at::Tensor image_out = layer("p2r_fuse", torch::cat({image, map.view({b, cr, h, w})}, 1));
  const at::Tensor points_out =
      layer("r2p_fuse", torch::cat({points.unsqueeze(3), layer("r2p_pre", pooled.unsqueeze(3))}, 1)).squeeze(3);
  EXPECT_EQ(points_out.size(1), cp);
  return {image_out, points_out};
}

TEST(Ffb6dFusion, MatchesTheLoopComputationAtAnEncoderAndADecoderStage) {
  torch::manual_seed(3);
  for (const std::string stage : {"ds1", "up2"}) {
    const int cr = 6, h = 4, w = 5, cp = 3, np = 7, k = 4, batch = 2;
    fusion::Ffb6dFusion block({});
    auto bound = block.Bind(Stage(stage, cr, h, w, cp, np));
    ASSERT_TRUE(bound.ok()) << bound.status().message();
    block.fusion()->eval();
    nn::NetworkInput input;
    const at::Tensor r2p = torch::randint(0, h * w, {batch, np, k}, torch::kLong);
    const at::Tensor p2r = torch::randint(0, np, {batch, h * w, 1}, torch::kLong);
    const int index = stage[2] - '0';
    auto& r2p_list = stage.starts_with("ds") ? input.r2p_ds : input.r2p_up;
    auto& p2r_list = stage.starts_with("ds") ? input.p2r_ds : input.p2r_up;
    for (int i = 0; i <= index; ++i) {
      // Other stages' entries have other shapes; only the block's own stage is read.
      r2p_list.push_back(i == index ? r2p : torch::zeros({batch, 1, 1}, torch::kLong));
      p2r_list.push_back(i == index ? p2r : torch::zeros({batch, 1, 1}, torch::kLong));
    }
    const at::Tensor image = torch::randn({batch, cr, h, w});
    const at::Tensor points = torch::randn({batch, cp, np});
    at::NoGradGuard no_grad;
    const auto [image_out, points_out] = block.Fuse(image, points, input).value();
    auto module = block.fusion();
    const auto [image_ref, points_ref] = LoopFusion(module, image, points, r2p, p2r);
    EXPECT_EQ(image_out.sizes(), image.sizes()) << stage;
    EXPECT_EQ(points_out.sizes(), points.sizes()) << stage;
    EXPECT_TRUE(torch::allclose(image_out, image_ref, 1e-5, 1e-6)) << stage;
    EXPECT_TRUE(torch::allclose(points_out, points_ref, 1e-5, 1e-6)) << stage;
  }
}

TEST(Ffb6dFusion, LayersFollowTheChannelTable) {
  // docs/references.md §3.7 at ds3: RGB 1024, points 512: r2p_pre 1024→512, r2p_fuse 1024→512,
  // p2r_pre 512→1024, p2r_fuse 2048→1024.
  fusion::Ffb6dFusion block({});
  ASSERT_TRUE(block.Bind(Stage("ds3", 1024, 60, 80, 512, 50)).ok());
  std::map<std::string, std::vector<int64_t>> shapes;
  for (const auto& p : block.module()->named_parameters()) shapes[p.key()] = p.value().sizes().vec();
  EXPECT_EQ(shapes["r2p_pre.conv.weight"], (std::vector<int64_t>{512, 1024, 1, 1}));
  EXPECT_EQ(shapes["r2p_fuse.conv.weight"], (std::vector<int64_t>{512, 1024, 1, 1}));
  EXPECT_EQ(shapes["p2r_pre.conv.weight"], (std::vector<int64_t>{1024, 512, 1, 1}));
  EXPECT_EQ(shapes["p2r_fuse.conv.weight"], (std::vector<int64_t>{1024, 2048, 1, 1}));
  EXPECT_EQ(shapes["p2r_fuse.bn.weight"], (std::vector<int64_t>{1024}));
  EXPECT_EQ(shapes.size(), 12u);  // 4 × (conv weight, bn weight, bn bias); no conv bias
}

TEST(Ffb6dFusion, RefusesStagesWithoutIndicesAndNamesMissingIndices) {
  fusion::Ffb6dFusion up3({});
  auto refused = up3.Bind(Stage("up3", 8, 8, 8, 8, 16));
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("fusion/ffb6d at stage 'up3'"), std::string::npos);
  fusion::Ffb6dFusion block({});
  ASSERT_TRUE(block.Bind(Stage("ds2", 4, 3, 3, 4, 5)).ok());
  nn::NetworkInput input;  // no fusion indices (preprocess without fusion_indices)
  const auto missing = block.Fuse(torch::zeros({1, 4, 3, 3}), torch::zeros({1, 4, 5}), input);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_NE(missing.status().message().find("r2p_ds[2]"), std::string::npos) << missing.status().message();
  EXPECT_NE(missing.status().message().find("fusion_indices: true"), std::string::npos) << missing.status().message();
  // An index map of another stride: named with the expected pixel count.
  input.r2p_ds.assign(3, torch::zeros({1, 5, 2}, torch::kLong));
  input.p2r_ds.assign(3, torch::zeros({1, 4, 1}, torch::kLong));
  const auto stride = block.Fuse(torch::zeros({1, 4, 3, 3}), torch::zeros({1, 4, 5}), input);
  ASSERT_FALSE(stride.ok());
  EXPECT_NE(stride.status().message().find("p2r_ds[2] must be int64 1×9×1"), std::string::npos)
      << stride.status().message();
}

TEST(Ffb6dFusion, GradientsReachEveryParameterAndBothInputs) {
  torch::manual_seed(4);
  fusion::Ffb6dFusion block({});
  ASSERT_TRUE(block.Bind(Stage("up0", 5, 4, 4, 3, 6)).ok());
  block.fusion()->train();
  nn::NetworkInput input;
  input.r2p_up = {torch::randint(0, 16, {2, 6, 3}, torch::kLong)};
  input.p2r_up = {torch::randint(0, 6, {2, 16, 1}, torch::kLong)};
  const at::Tensor image = torch::randn({2, 5, 4, 4}, torch::requires_grad());
  const at::Tensor points = torch::randn({2, 3, 6}, torch::requires_grad());
  const auto [a, b] = block.Fuse(image, points, input).value();
  ((a * torch::randn_like(a)).sum() + (b * torch::randn_like(b)).sum()).backward();
  for (const auto& p : block.module()->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_GT(p.value().grad().abs().max().item<float>(), 0.0f) << p.key();
  }
  EXPECT_GT(image.grad().abs().max().item<float>(), 0.0f);
  EXPECT_GT(points.grad().abs().max().item<float>(), 0.0f);
}

// ---- PointNet++ sampling and grouping against brute force ----------------------------------

Points3f RandomPoints(int n, unsigned seed, float extent) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-extent, extent);
  Points3f p(n, 3);
  for (int i = 0; i < n; ++i) p.row(i) << u(rng), u(rng), 1.0f + u(rng);
  return p;
}

// furthest_point_sample written out: start at 0, keep min squared distances, argmax (first max).
std::vector<int> BruteFps(const Points3f& p, int k) {
  std::vector<int> out = {0};
  std::vector<double> d(static_cast<std::size_t>(p.rows()), std::numeric_limits<double>::infinity());
  while (static_cast<int>(out.size()) < k) {
    int best = 0;
    double best_d = -1;
    for (int i = 0; i < p.rows(); ++i) {
      d[i] = std::min(d[i], (p.row(i) - p.row(out.back())).cast<double>().squaredNorm());
      if (d[i] > best_d) {
        best_d = d[i];
        best = i;
      }
    }
    out.push_back(best);
  }
  return out;
}

TEST(PointNet2Grouping, FurthestPointSamplingMatchesBruteForce) {
  const Points3f p = RandomPoints(700, 1, 0.3f);
  EXPECT_EQ(backbones::PointNet2Fps(p, 64), BruteFps(p, 64));
  EXPECT_EQ(backbones::PointNet2Fps(p, 1), std::vector<int>{0});
  // Every pick is distinct.
  std::vector<int> all = backbones::PointNet2Fps(p, 700);
  std::sort(all.begin(), all.end());
  EXPECT_EQ(std::unique(all.begin(), all.end()), all.end());
}

TEST(PointNet2Grouping, BallQueryMatchesTheReferenceKernelLoop) {
  const Points3f p = RandomPoints(3000, 2, 0.2f);
  Points3f centres(40, 3);
  for (int i = 0; i < 40; ++i) centres.row(i) = p.row(i * 70);
  centres.row(39) << 5.0f, 5.0f, 5.0f;  // nothing within reach: all 0
  for (const float radius : {0.01f, 0.03f, 0.1f}) {
    for (const int nsample : {16, 32}) {
      const auto got = backbones::BallQuery(p, centres, radius, nsample);
      ASSERT_EQ(got.rows(), 40);
      ASSERT_EQ(got.cols(), nsample);
      for (int c = 0; c < 40; ++c) {
        // The CUDA kernel's loop (pointnet2 ball_query_gpu.cu).
        std::vector<int> expected(static_cast<std::size_t>(nsample), 0);
        int count = 0;
        for (int i = 0; i < p.rows() && count < nsample; ++i) {
          const float dx = p(i, 0) - centres(c, 0), dy = p(i, 1) - centres(c, 1), dz = p(i, 2) - centres(c, 2);
          if (dx * dx + dy * dy + dz * dz < radius * radius) {
            if (count == 0) std::fill(expected.begin(), expected.end(), i);
            expected[static_cast<std::size_t>(count++)] = i;
          }
        }
        for (int s = 0; s < nsample; ++s) ASSERT_EQ(got(c, s), expected[s]) << "r " << radius << " c " << c << " s " << s;
      }
    }
  }
}

TEST(PointNet2Grouping, ThreeNearestMatchesBruteForceAndWeightsSumToOne) {
  const Points3f known = RandomPoints(200, 3, 0.5f);
  const Points3f queries = RandomPoints(300, 4, 0.5f);
  const auto got = backbones::ThreeNearest(known, queries);
  for (int q = 0; q < queries.rows(); ++q) {
    std::vector<std::pair<float, int>> d;
    for (int i = 0; i < known.rows(); ++i) d.emplace_back((known.row(i) - queries.row(q)).squaredNorm(), i);
    std::sort(d.begin(), d.end());
    double norm = 0;
    for (int j = 0; j < 3; ++j) norm += 1.0 / (std::sqrt(d[j].first) + 1e-8);
    for (int j = 0; j < 3; ++j) {
      ASSERT_EQ(got.index(q, j), d[j].second) << q;
      EXPECT_NEAR(got.weight(q, j), (1.0 / (std::sqrt(d[j].first) + 1e-8)) / norm, 1e-5) << q;
    }
    EXPECT_NEAR(got.weight.row(q).sum(), 1.0f, 1e-5f);
  }
}

// ---- the backbone ------------------------------------------------------------------------------

nn::NetworkInput CloudInput(int batch, int n, unsigned seed) {
  nn::NetworkInput input;
  input.cloud = torch::empty({batch, 9, n});
  for (int b = 0; b < batch; ++b) {
    const Points3f p = RandomPoints(n, seed + b, 0.25f);
    for (int i = 0; i < n; ++i) {
      for (int d = 0; d < 3; ++d) input.cloud[b][d][i] = p(i, d);
    }
  }
  input.cloud.narrow(1, 3, 3).uniform_(0, 255);
  input.cloud.narrow(1, 6, 3).uniform_(-1, 1);
  return input;
}

TEST(PointNet2Backbone, PaperSizesGiveTheReferenceStageTable) {
  backbones::PointNet2Backbone net({});
  ASSERT_TRUE(net.Bind(480, 640, 12288).ok());
  const std::vector<std::pair<int, int>> expected = {{96, 2048},  {256, 1024}, {512, 512},  {1024, 128},
                                                     {512, 512},  {512, 1024}, {256, 2048}, {128, 12288}};
  const auto stages = net.Stages();
  ASSERT_EQ(stages.size(), 8u);
  for (std::size_t i = 0; i < 8; ++i) {
    EXPECT_EQ(stages[i].stage, (i < 4 ? "ds" : "up") + std::to_string(i % 4));
    EXPECT_EQ(stages[i].point_channels, expected[i].first) << stages[i].stage;
    EXPECT_EQ(stages[i].num_points, expected[i].second) << stages[i].stage;
  }
  std::map<std::string, std::vector<int64_t>> shapes;
  for (const auto& p : net.module()->named_parameters()) shapes[p.key()] = p.value().sizes().vec();
  EXPECT_EQ(shapes["SA_modules.0.mlps.0.layer0.conv.weight"], (std::vector<int64_t>{16, 9, 1, 1}));
  EXPECT_EQ(shapes["SA_modules.3.mlps.1.layer1.conv.weight"], (std::vector<int64_t>{384, 256, 1, 1}));
  EXPECT_EQ(shapes["FP_modules.3.mlp.layer0.conv.weight"], (std::vector<int64_t>{512, 1536, 1, 1}));
  EXPECT_EQ(shapes["FP_modules.0.mlp.layer0.conv.weight"], (std::vector<int64_t>{128, 262, 1, 1}));
  EXPECT_EQ(shapes["FP_modules.0.mlp.layer1.bn.weight"], (std::vector<int64_t>{128}));
}

TEST(PointNet2Backbone, BindRefusesBadParamsNamingThem) {
  backbones::PointNet2Options o;
  o.npoints = {2048, 4096, 512, 128};
  EXPECT_NE(backbones::PointNet2Backbone(o).Bind(8, 8, 12288).message().find("npoints[1]"), std::string::npos);
  o = {};
  EXPECT_NE(backbones::PointNet2Backbone(o).Bind(8, 8, 1000).message().find("npoints[0]"), std::string::npos);
  o.radii = {0.1};
  EXPECT_NE(backbones::PointNet2Backbone(o).Bind(8, 8, 12288).message().find("radii"), std::string::npos);
  o = {};
  o.width = 0.01;
  EXPECT_NE(backbones::PointNet2Backbone(o).Bind(8, 8, 12288).message().find("width"), std::string::npos);
}

TEST(PointNet2Backbone, StageShapesAndGradientsReachEveryParameter) {
  torch::manual_seed(9);
  backbones::PointNet2Options o;
  o.width = 0.25;
  o.npoints = {64, 32, 16, 4};
  o.radii = {0.05, 0.1, 0.1, 0.2, 0.2, 0.3, 0.3, 0.5};
  o.nsamples = {4, 8};
  backbones::PointNet2Backbone net(o);
  ASSERT_TRUE(net.Bind(8, 8, 256).ok());
  const nn::NetworkInput input = CloudInput(2, 256, 20);
  net.module()->train();
  auto state = net.Begin(input).value();
  EXPECT_EQ(state.features.sizes(), (c10::IntArrayRef{2, 6, 256}));
  const auto stages = net.Stages();
  for (const auto& stage : stages) {
    ASSERT_TRUE(net.RunStage(stage.stage, input, state).ok()) << stage.stage;
    EXPECT_EQ(state.features.sizes(), (c10::IntArrayRef{2, stage.point_channels, stage.num_points})) << stage.stage;
  }
  const at::Tensor out = state.features;
  (out * torch::randn_like(out)).sum().backward();
  int checked = 0;
  for (const auto& p : net.module()->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_GT(p.value().grad().abs().max().item<float>(), 0.0f) << p.key();
    ++checked;
  }
  EXPECT_EQ(checked, 3 * (4 * 2 * 3 + 4 * 2));  // (conv, bn weight, bn bias) per layer
}

TEST(PointNet2Backbone, FirstSetAbstractionEqualsAHandComputation) {
  torch::manual_seed(10);
  backbones::PointNet2Options o;
  o.width = 0.25;
  o.npoints = {32, 16, 8, 4};
  o.nsamples = {4, 6};
  o.radii = {0.08, 0.15, 0.2, 0.3, 0.3, 0.4, 0.4, 0.6};
  backbones::PointNet2Backbone net(o);
  ASSERT_TRUE(net.Bind(8, 8, 128).ok());
  net.module()->eval();
  const nn::NetworkInput input = CloudInput(1, 128, 30);
  at::NoGradGuard no_grad;
  auto state = net.Begin(input).value();
  ASSERT_TRUE(net.RunStage("ds0", input, state).ok());
  const at::Tensor got = state.features[0];  // C×32
  // By hand: FPS, ball query (brute force), grouped [Δxyz ‖ features] through the MLP layers.
  Points3f p(128, 3);
  for (int i = 0; i < 128; ++i) {
    for (int d = 0; d < 3; ++d) p(i, d) = input.cloud[0][d][i].item<float>();
  }
  const std::vector<int> centres = BruteFps(p, 32);
  auto children = net.module()->named_modules();
  std::vector<at::Tensor> scales;
  for (int s = 0; s < 2; ++s) {
    const float r = static_cast<float>(o.radii[s]);
    at::Tensor grouped = torch::zeros({1, 9, 32, o.nsamples[s]});
    for (int c = 0; c < 32; ++c) {
      std::vector<int> found;
      for (int i = 0; i < 128 && static_cast<int>(found.size()) < o.nsamples[s]; ++i) {
        if ((p.row(i) - p.row(centres[c])).squaredNorm() < r * r) found.push_back(i);
      }
      ASSERT_FALSE(found.empty());
      while (static_cast<int>(found.size()) < o.nsamples[s]) found.push_back(found[0]);
      for (int j = 0; j < o.nsamples[s]; ++j) {
        for (int d = 0; d < 3; ++d) grouped[0][d][c][j] = p(found[j], d) - p(centres[c], d);
        for (int f = 0; f < 6; ++f) grouped[0][3 + f][c][j] = input.cloud[0][3 + f][found[j]];
      }
    }
    at::Tensor x = grouped;
    for (int k = 0; k < 3; ++k) {
      const std::string prefix = "SA_modules.0.mlps." + std::to_string(s) + ".layer" + std::to_string(k);
      const auto conv = children[prefix + ".conv"]->as<torch::nn::Conv2dImpl>();
      const auto bn = children[prefix + ".bn"]->as<torch::nn::BatchNorm2dImpl>();
      x = torch::relu(bn->forward(conv->forward(x)));
    }
    scales.push_back(std::get<0>(x.max(3))[0]);
  }
  const at::Tensor expected = torch::cat(scales, 0);
  ASSERT_EQ(got.sizes(), expected.sizes());
  EXPECT_TRUE(torch::allclose(got, expected, 1e-4, 1e-5)) << (got - expected).abs().max().item<float>();
}

TEST(PointNet2Backbone, SameSeedSameWeightsAndOutputs) {
  backbones::PointNet2Options o;
  o.width = 0.25;
  o.npoints = {64, 32, 16, 4};
  auto run = [&](uint64_t seed) {
    torch::manual_seed(seed);
    backbones::PointNet2Backbone net(o);
    EXPECT_TRUE(net.Bind(8, 8, 256).ok());
    net.module()->eval();
    const nn::NetworkInput input = CloudInput(1, 256, 40);
    at::NoGradGuard no_grad;
    auto state = net.Begin(input).value();
    for (const auto& stage : net.Stages()) EXPECT_TRUE(net.RunStage(stage.stage, input, state).ok()) << stage.stage;
    return state.features;
  };
  EXPECT_TRUE(at::equal(run(1), run(1)));
  EXPECT_FALSE(at::equal(run(1), run(2)));
}

// color_scale s multiplies the colour rows before the first layer: the same weights on the original
// cloud give what scale 1 gives on a cloud whose colours were multiplied by s, and not what scale 1
// gives on the original (the reference's input is unchanged by the default).
TEST(PointNet2Backbone, ColorScaleMultipliesTheColourRowsOnly) {
  backbones::PointNet2Options o;
  o.width = 0.25;
  o.npoints = {64, 32, 16, 4};
  auto run = [&](double scale, const nn::NetworkInput& input) {
    torch::manual_seed(3);
    o.color_scale = scale;
    backbones::PointNet2Backbone net(o);
    EXPECT_TRUE(net.Bind(8, 8, 256).ok());
    net.module()->eval();
    at::NoGradGuard no_grad;
    auto state = net.Begin(input).value();
    for (const auto& stage : net.Stages()) EXPECT_TRUE(net.RunStage(stage.stage, input, state).ok()) << stage.stage;
    return state.features;
  };
  const nn::NetworkInput input = CloudInput(1, 256, 41);
  nn::NetworkInput scaled = input;
  scaled.cloud = input.cloud.clone();
  scaled.cloud.narrow(1, 3, 3).div_(255.0);
  const at::Tensor original = input.cloud.clone();
  const at::Tensor with_option = run(1.0 / 255.0, input);
  EXPECT_TRUE(at::allclose(with_option, run(1.0, scaled), 1e-5, 1e-6));
  EXPECT_FALSE(at::allclose(with_option, run(1.0, input), 1e-3, 1e-3));
  EXPECT_TRUE(at::equal(input.cloud, original));  // the input itself is not scaled in place
}

}  // namespace
}  // namespace posevote
