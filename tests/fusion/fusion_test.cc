// Tests of the fusion family (fusion/dftr, fusion/densefusion, fusion/concat) and the heads family
// (head/keypoint_offsets): chunked attention against a plain double-precision attention, shapes at
// tiny and paper sizes, the two DFTr variants, gradients, seeding, DenseFusion against a hand
// computation, the head's layout, and creation through the real plugin loader.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "fusion/densefusion.h"
#include "fusion/dftr.h"
#include "heads/keypoint_offsets.h"
#include "posevote/nn/conv.h"
#include "posevote/config/node.h"
#include "posevote/plugin/loader.h"

#include "stage_shape.h"

namespace posevote {
namespace {

using fusion::DftrBlock;
using fusion::DftrBlockConfig;
using fusion::DftrFusion;
using fusion::DftrOptions;
using fusion::DftrVariant;

using nn_test::Stage;

double MaxAbsDiff(const at::Tensor& a, const at::Tensor& b) {
  return (a.to(at::kDouble) - b.to(at::kDouble)).abs().max().item<double>();
}

std::int64_t CountParameters(const torch::nn::Module& module) {
  std::int64_t count = 0;
  for (const auto& p : module.parameters()) count += p.numel();
  return count;
}

// The independent reference: the full score matrix in double precision.
at::Tensor PlainAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v, double scale) {
  const at::Tensor qd = q.to(at::kDouble), kd = k.to(at::kDouble), vd = v.to(at::kDouble);
  return at::matmul(at::softmax(at::matmul(qd, kd.transpose(-2, -1)) * scale, -1), vd);
}

DftrBlockConfig TinyBlock(DftrVariant variant) {
  DftrBlockConfig config;
  config.dim = 16;
  config.heads = 2;
  config.layers = 2;
  config.dropout = 0.1;
  config.variant = variant;
  config.attention_chunk = 5;
  config.image_tokens = 30;
  config.point_tokens = 7;
  return config;
}

// The message of a refused call, or "<ok>" when it succeeded.
std::string ErrorMessage(const util::Status& status) { return status.ok() ? "<ok>" : status.message(); }
template <typename T>
std::string ErrorMessage(const util::Result<T>& result) {
  return ErrorMessage(result.status());
}

TEST(ChunkedAttention, EqualsPlainAttentionForEveryChunkSize) {
  torch::manual_seed(11);
  const at::Tensor q = torch::randn({2, 3, 37, 8}) * 2.0;
  const at::Tensor k = torch::randn({2, 3, 41, 8}) * 2.0;
  const at::Tensor v = torch::randn({2, 3, 41, 8});
  const double scale = 1.0 / std::sqrt(8.0);
  const at::Tensor expected = PlainAttention(q, k, v, scale);
  // 1, 5, 16 and 36 do not divide 37; 0 and 64 take all rows at once.
  for (const std::int64_t chunk : {0, 1, 5, 16, 36, 37, 64}) {
    const at::Tensor got = fusion::ChunkedAttention(q, k, v, scale, chunk, 0.5, /*training=*/false);
    ASSERT_EQ(got.sizes(), expected.sizes());
    EXPECT_LT(MaxAbsDiff(got, expected), 1e-5) << "chunk " << chunk;
  }
}

// Without autograd ChunkedAttention takes its buffered path (one score buffer for every chunk and
// head, softmax in place, products written into the output rows); with autograd the graph path.
// Both compute the same products on the same operands. Inputs in SplitHeads' layout (permuted
// views, as the DFTr blocks pass them) and 3-D.
TEST(ChunkedAttention, BufferedInferencePathEqualsTheGraphPath) {
  torch::manual_seed(12);
  const at::Tensor q4 = (torch::randn({2, 37, 3, 8}) * 2.0).permute({0, 2, 1, 3});
  const at::Tensor k4 = (torch::randn({2, 41, 3, 8}) * 2.0).permute({0, 2, 1, 3});
  const at::Tensor v4 = torch::randn({2, 41, 3, 8}).permute({0, 2, 1, 3});
  const double scale = 1.0 / std::sqrt(8.0);
  for (const bool four_d : {true, false}) {
    const at::Tensor q = four_d ? q4 : q4[1], k = four_d ? k4 : k4[1], v = four_d ? v4 : v4[1];
    for (const std::int64_t chunk : {0, 5, 16, 37}) {
      at::Tensor buffered;
      {
        torch::NoGradGuard no_grad;
        buffered = fusion::ChunkedAttention(q, k, v, scale, chunk, 0.5, /*training=*/false);
      }
      const at::Tensor graph =
          fusion::ChunkedAttention(q.detach().requires_grad_(true), k, v, scale, chunk, 0.5, /*training=*/false);
      ASSERT_TRUE(graph.requires_grad());  // the graph path ran
      ASSERT_EQ(buffered.sizes(), graph.sizes());
      EXPECT_LT(MaxAbsDiff(buffered, graph.detach()), 1e-6) << (four_d ? "4-D" : "3-D") << ", chunk " << chunk;
      EXPECT_LT(MaxAbsDiff(buffered, PlainAttention(q, k, v, scale)), 1e-5);
      // B×h×M×d in B×M×h×d memory: MergeHeads' permute + reshape is then a view.
      if (four_d) EXPECT_TRUE(buffered.permute({0, 2, 1, 3}).is_contiguous());
    }
  }
}

TEST(DftrBlock, ChunkedSelfAttentionEqualsUnchunkedBlock) {
  torch::manual_seed(3);
  DftrBlock block(TinyBlock(DftrVariant::kPaper));
  block->eval();
  torch::NoGradGuard no_grad;
  for (auto& p : block->parameters()) p.normal_(0.0, 0.3);  // make the attention far from uniform
  const at::Tensor rgb = torch::randn({2, 16, 30}), points = torch::randn({2, 16, 7});
  block->set_attention_chunk(0);
  const auto [rgb_plain, points_plain] = block->forward(rgb, points);
  for (const std::int64_t chunk : {1, 4, 7, 36, 37}) {
    block->set_attention_chunk(chunk);
    const auto [rgb_chunked, points_chunked] = block->forward(rgb, points);
    EXPECT_LT(MaxAbsDiff(rgb_chunked, rgb_plain), 1e-5) << "chunk " << chunk;
    EXPECT_LT(MaxAbsDiff(points_chunked, points_plain), 1e-5) << "chunk " << chunk;
  }
}

TEST(DftrBlock, ReleasedVariantGivesEveryTokenTheSameVectorPaperDoesNot) {
  const at::Tensor rgb = torch::randn({2, 16, 30}), points = torch::randn({2, 16, 7});
  torch::manual_seed(5);
  DftrBlock released(TinyBlock(DftrVariant::kReleased));
  torch::manual_seed(5);
  DftrBlock paper(TinyBlock(DftrVariant::kPaper));  // same seed, same construction order: same weights
  released->eval();
  paper->eval();
  torch::NoGradGuard no_grad;
  const auto [rgb_released, points_released] = released->CrossAttend(rgb, points);
  const auto [rgb_paper, points_paper] = paper->CrossAttend(rgb, points);
  // released: F_r' = g_r + z for every token, so all tokens equal token 0.
  EXPECT_EQ(MaxAbsDiff(rgb_released, rgb_released.narrow(2, 0, 1).expand_as(rgb_released)), 0.0);
  EXPECT_EQ(MaxAbsDiff(points_released, points_released.narrow(2, 0, 1).expand_as(points_released)), 0.0);
  // paper: F_r' = F_r + z keeps the per-token content...
  EXPECT_GT(MaxAbsDiff(rgb_paper, rgb_paper.narrow(2, 0, 1).expand_as(rgb_paper)), 0.5);
  EXPECT_GT(MaxAbsDiff(points_paper, points_paper.narrow(2, 0, 1).expand_as(points_paper)), 0.5);
  // ...and adds the same z to every token; z_r is the same in both variants (it depends only on
  // max(F_r) and F_p), so F_r'(paper) − F_r = F_r'(released) − max_tokens F_r.
  const at::Tensor z_paper = rgb_paper - rgb;
  EXPECT_LT(MaxAbsDiff(z_paper, z_paper.narrow(2, 0, 1).expand_as(z_paper)), 1e-5);
  const at::Tensor g_r = std::get<0>(rgb.max(2, /*keepdim=*/true));
  EXPECT_LT(MaxAbsDiff(z_paper, (rgb_released - g_r)), 1e-5);
}

TEST(DftrFusion, TinyStageShapes) {
  torch::manual_seed(1);
  DftrOptions options;
  options.dim = 16;
  options.attention_chunk = 7;
  const auto block_owner = DftrFusion::Create(options).value();
  DftrFusion& block = *block_owner;
  const nn::StageShape stage = Stage("ds3", 8, 5, 6, 6, 7);
  auto bound = block.Bind(stage);
  ASSERT_TRUE(bound.ok()) << bound.status().ToString();
  EXPECT_EQ(bound.value().image_channels, 8);
  EXPECT_EQ(bound.value().num_points, 7);
  const auto [image, points] =
      block.Fuse(torch::randn({2, 8, 5, 6}), torch::randn({2, 6, 7}), nn::NetworkInput{}).value();
  EXPECT_EQ(image.sizes(), (std::vector<std::int64_t>{2, 8, 5, 6}));
  EXPECT_EQ(points.sizes(), (std::vector<std::int64_t>{2, 6, 7}));
  // The positional embedding covers all 5·6 + 7 tokens.
  EXPECT_EQ(block.wrapper()->block()->named_parameters()["pos_emb"].sizes(), (std::vector<std::int64_t>{1, 37, 16}));
}

TEST(DftrFusion, TokenCountMismatchIsAnErrorNamingTheStage) {
  DftrOptions options;
  options.dim = 16;
  const auto block_owner = DftrFusion::Create(options).value();
  DftrFusion& block = *block_owner;
  ASSERT_TRUE(block.Bind(Stage("up0", 8, 5, 6, 6, 7)).ok());
  const std::string image_message =
      ErrorMessage(block.Fuse(torch::randn({1, 8, 6, 6}), torch::randn({1, 6, 7}), nn::NetworkInput{}));
  EXPECT_NE(image_message.find("stage 'up0'"), std::string::npos) << image_message;
  EXPECT_NE(image_message.find("37 tokens"), std::string::npos) << image_message;
  const std::string point_message =
      ErrorMessage(block.Fuse(torch::randn({1, 8, 5, 6}), torch::randn({1, 6, 8}), nn::NetworkInput{}));
  EXPECT_NE(point_message.find("stage 'up0'"), std::string::npos) << point_message;
}

TEST(DftrFusion, BindErrorsNameTheStage) {
  // heads must divide dim: a cross-field rule of the schema, refused when the block is made
  // (a Status, no exception), with the message Resolve gives for the same params in a file.
  DftrOptions options;
  options.dim = 10;
  options.heads = 3;
  const auto bad_heads = DftrFusion::Create(options);
  ASSERT_FALSE(bad_heads.ok());
  EXPECT_EQ(bad_heads.status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(bad_heads.status().message(), "fusion/dftr.heads: heads (3) must divide dim (10)");
  util::Diagnostics diagnostics;
  fusion::DftrSchema().schema().Resolve(*config::ParseYamlString("dim: 10\nheads: 3\n", "dftr.yaml", diagnostics),
                                        "fusion.params", nullptr, diagnostics);
  EXPECT_EQ(diagnostics.ToString(), "dftr.yaml:2:8: error: fusion.params.heads: heads (3) must divide dim (10)\n");

  const auto no_points_owner = DftrFusion::Create(DftrOptions{}).value();
  DftrFusion& no_points = *no_points_owner;
  const auto points_result = no_points.Bind(Stage("up0", 8, 5, 6, 0, 0));
  ASSERT_FALSE(points_result.ok());
  EXPECT_EQ(points_result.status().code(), util::StatusCode::kFailedPrecondition);
  EXPECT_NE(points_result.status().message().find("'up0'"), std::string::npos);
}

// Closed-form parameter counts of docs/references.md §1.4 (block) and §1.3 (wrapper).
std::int64_t BlockParameters(std::int64_t d, std::int64_t tokens, std::int64_t ratio, std::int64_t layers) {
  const std::int64_t cross = 2 * (4 * d * d + d);                                // wq, wk, wv without bias; proj with
  const std::int64_t layer = 4 * (d * d + d) + 2 * (2 * d) +                     // MHSA, two LayerNorms
                             (d * ratio * d + ratio * d) + (ratio * d * d + d);  // MLP
  return cross + tokens * d + layers * layer + 2 * d;                            // + pos-emb, final LayerNorm
}
std::int64_t WrapperParameters(std::int64_t image_c, std::int64_t point_c, std::int64_t d) {
  return 2 * (image_c * d + point_c * d) + 2 * (2 * d + image_c + point_c);  // 4 bias-free convs + BN
}

TEST(DftrFusion, ParameterCountsAtPaperSizesMatchTheAnchors) {
  DftrOptions ds3_options;
  ds3_options.dim = 2048;
  const auto ds3_owner = DftrFusion::Create(ds3_options).value();
  DftrFusion& ds3 = *ds3_owner;
  ASSERT_TRUE(ds3.Bind(Stage("ds3", 1024, 60, 80, 512, 50)).ok());
  const std::int64_t ds3_block = CountParameters(*ds3.wrapper()->block());
  const std::int64_t ds3_total = CountParameters(*ds3.module());
  EXPECT_EQ(ds3_block, BlockParameters(2048, 4850, 2, 1));
  EXPECT_EQ(ds3_total - ds3_block, WrapperParameters(1024, 512, 2048));
  EXPECT_NEAR(ds3_block / 1e6, 77.1, 0.05);               // docs/references.md §1.4: ≈ 77.1 M
  EXPECT_NEAR((ds3_total - ds3_block) / 1e6, 6.3, 0.05);  // docs/references.md §1.4: + 6.3 M

  const auto up0_owner = DftrFusion::Create(DftrOptions{}).value();

  DftrFusion& up0 = *up0_owner;  // dim 512
  ASSERT_TRUE(up0.Bind(Stage("up0", 256, 120, 160, 256, 200)).ok());
  const std::int64_t up0_block = CountParameters(*up0.wrapper()->block());
  const std::int64_t up0_total = CountParameters(*up0.module());
  EXPECT_EQ(up0_block, BlockParameters(512, 19400, 2, 1));
  EXPECT_EQ(up0_total - up0_block, WrapperParameters(256, 256, 512));
  EXPECT_NEAR(up0_block / 1e6, 14.1, 0.05);               // docs/references.md §1.4: ≈ 14.1 M
  EXPECT_NEAR((up0_total - up0_block) / 1e6, 0.5, 0.05);  // docs/references.md §1.4: + 0.5 M
  std::printf("params: ds3 block %lld + wrapper %lld, up0 block %lld + wrapper %lld\n",
              static_cast<long long>(ds3_block), static_cast<long long>(ds3_total - ds3_block),
              static_cast<long long>(up0_block), static_cast<long long>(up0_total - up0_block));
}

TEST(DftrFusion, Up0FullSizeForwardInEval) {
  torch::manual_seed(2);
  const auto up0_owner = DftrFusion::Create(DftrOptions{}).value();
  DftrFusion& up0 = *up0_owner;  // dim 512, 2 heads, 1 layer, chunks of 1024 query rows
  ASSERT_TRUE(up0.Bind(Stage("up0", 256, 120, 160, 256, 200)).ok());
  up0.module()->eval();
  torch::NoGradGuard no_grad;
  const at::Tensor image = torch::randn({1, 256, 120, 160}), points = torch::randn({1, 256, 200});
  const auto [image_out, points_out] = up0.Fuse(image, points, nn::NetworkInput{}).value();
  EXPECT_EQ(image_out.sizes(), image.sizes());
  EXPECT_EQ(points_out.sizes(), points.sizes());
  EXPECT_TRUE(torch::isfinite(image_out).all().item<bool>());
  EXPECT_TRUE(torch::isfinite(points_out).all().item<bool>());
  EXPECT_GT(MaxAbsDiff(image_out, image), 0.0);  // the residual branch is not zero
}

TEST(DftrFusion, Ds3FullSizeShapes) {
  DftrOptions options;
  options.dim = 2048;
  const auto ds3_owner = DftrFusion::Create(options).value();
  DftrFusion& ds3 = *ds3_owner;
  const auto bound = ds3.Bind(Stage("ds3", 1024, 60, 80, 512, 50));
  ASSERT_TRUE(bound.ok());
  EXPECT_EQ(bound.value().image_channels, 1024);
  EXPECT_EQ(ds3.wrapper()->block()->named_parameters()["pos_emb"].sizes(), (std::vector<std::int64_t>{1, 4850, 2048}));
}

void ExpectGradientOnEveryParameter(DftrVariant variant) {
  torch::manual_seed(9);
  DftrOptions options;
  options.dim = 16;
  options.attention_chunk = 6;
  options.variant = variant;
  const auto block_owner = DftrFusion::Create(options).value();
  DftrFusion& block = *block_owner;
  ASSERT_TRUE(block.Bind(Stage("ds3", 8, 5, 6, 6, 7)).ok());
  block.module()->train();
  const auto [image, points] =
      block.Fuse(torch::randn({2, 8, 5, 6}), torch::randn({2, 6, 7}), nn::NetworkInput{}).value();
  // A random projection: a plain sum would be blind to BN-normalised directions.
  const at::Tensor loss = (image * torch::randn_like(image)).sum() + (points * torch::randn_like(points)).sum();
  loss.backward();
  for (const auto& item : block.module()->named_parameters()) {
    ASSERT_TRUE(item.value().grad().defined()) << item.key();
    EXPECT_GT(item.value().grad().abs().sum().item<double>(), 0.0) << (variant == DftrVariant::kReleased ? "released" : "paper") << ": " << item.key();
  }
}

TEST(DftrFusion, GradientsReachEveryParameterPaper) { ExpectGradientOnEveryParameter(DftrVariant::kPaper); }
// With attention dropout on: without it the released variant's RGB→point keys are all equal, so
// pre_r2p_attn.{wq,wk} get no gradient (plugins/fusion/README.md, "Variants").
TEST(DftrFusion, GradientsReachEveryParameterReleased) { ExpectGradientOnEveryParameter(DftrVariant::kReleased); }

at::Tensor RunSeeded(std::uint64_t seed) {
  torch::manual_seed(seed);
  DftrOptions options;
  options.dim = 16;
  const auto block_owner = DftrFusion::Create(options).value();
  DftrFusion& block = *block_owner;
  EXPECT_TRUE(block.Bind(Stage("up0", 8, 5, 6, 6, 7)).ok());
  block.module()->train();  // dropout active: the seed must fix its masks too
  const auto [image, points] =
      block.Fuse(torch::randn({2, 8, 5, 6}), torch::randn({2, 6, 7}), nn::NetworkInput{}).value();
  return at::cat({image.flatten(), points.flatten()}).detach();
}

TEST(DftrFusion, SameSeedGivesIdenticalOutputs) {
  const at::Tensor first = RunSeeded(42), second = RunSeeded(42), other = RunSeeded(43);
  EXPECT_TRUE(torch::equal(first, second));
  EXPECT_FALSE(torch::equal(first, other));
}

// --- final fusions -------------------------------------------------------------------------------

TEST(GatherPixels, PicksRowMajorPixelsAndRejectsBadIndices) {
  const at::Tensor image = torch::arange(2 * 2 * 2 * 3, torch::kFloat).view({2, 2, 2, 3});
  const at::Tensor choose = torch::tensor({5, 0, 3, 1, 4, 2}, torch::kLong).view({2, 3});
  const at::Tensor got = fusion::GatherPixels(image, choose).value();
  ASSERT_EQ(got.sizes(), (std::vector<std::int64_t>{2, 2, 3}));
  auto img = image.accessor<float, 4>();
  auto idx = choose.accessor<std::int64_t, 2>();
  auto out = got.accessor<float, 3>();
  for (int b = 0; b < 2; ++b) {
    for (int c = 0; c < 2; ++c) {
      for (int n = 0; n < 3; ++n) EXPECT_EQ(out[b][c][n], img[b][c][idx[b][n] / 3][idx[b][n] % 3]);
    }
  }
  const std::string message = ErrorMessage(fusion::GatherPixels(image, choose + 1));
  EXPECT_NE(message.find("choose"), std::string::npos) << message;
  EXPECT_NE(message.find("[0, 6)"), std::string::npos) << message;
}

TEST(DenseFusion, MatchesAHandComputation) {
  torch::manual_seed(4);
  fusion::DenseFusionOptions options;
  options.width = 4.0 / 256.0;  // local 4, hidden 8, global 16
  fusion::DenseFusionFinal final_fusion(options);
  const auto bound = final_fusion.Bind(Stage("final", 3, 2, 3, 2, 4));
  ASSERT_TRUE(bound.ok()) << bound.status().ToString();
  EXPECT_EQ(bound.value().image_channels, 0);
  EXPECT_EQ(bound.value().point_channels, 3 + 2 + 2 * 4 + 16);
  const at::Tensor image = torch::randn({2, 3, 2, 3}), points = torch::randn({2, 2, 4});
  nn::NetworkInput input;
  input.choose = torch::tensor({5, 0, 2, 5, 1, 3, 4, 0}, torch::kLong).view({2, 4});
  torch::NoGradGuard no_grad;
  const auto [none, fused] = final_fusion.Fuse(image, points, input).value();
  EXPECT_FALSE(none.defined());
  ASSERT_EQ(fused.sizes(), (std::vector<std::int64_t>{2, 29, 4}));

  auto params = final_fusion.module()->named_parameters();
  // y[o][n] = max(0, b[o] + Σ_i W[o][i] x[i][n]) with plain loops, in double.
  auto conv_relu = [&](const std::string& name, const std::vector<std::vector<double>>& x) {
    const at::Tensor w = params[name + ".weight"].to(at::kDouble), bias = params[name + ".bias"].to(at::kDouble);
    auto wa = w.accessor<double, 3>();
    auto ba = bias.accessor<double, 1>();
    std::vector<std::vector<double>> y(static_cast<std::size_t>(w.size(0)), std::vector<double>(x[0].size()));
    for (std::size_t o = 0; o < y.size(); ++o) {
      for (std::size_t n = 0; n < x[0].size(); ++n) {
        double s = ba[static_cast<std::int64_t>(o)];
        for (std::size_t i = 0; i < x.size(); ++i)
          s += wa[static_cast<std::int64_t>(o)][static_cast<std::int64_t>(i)][0] * x[i][n];
        y[o][n] = std::max(0.0, s);
      }
    }
    return y;
  };
  auto img = image.accessor<float, 4>();
  auto pts = points.accessor<float, 3>();
  auto idx = input.choose.accessor<std::int64_t, 2>();
  auto got = fused.accessor<float, 3>();
  for (int b = 0; b < 2; ++b) {
    std::vector<std::vector<double>> rgb(3, std::vector<double>(4)), cld(2, std::vector<double>(4));
    for (int n = 0; n < 4; ++n) {
      for (int c = 0; c < 3; ++c) rgb[c][n] = img[b][c][idx[b][n] / 3][idx[b][n] % 3];
      for (int c = 0; c < 2; ++c) cld[c][n] = pts[b][c][n];
    }
    std::vector<std::vector<double>> expected = rgb;  // feat_1 = [rgb ‖ pts]
    expected.insert(expected.end(), cld.begin(), cld.end());
    const auto hidden = conv_relu("conv4", conv_relu("conv3", expected));
    for (const auto& row : conv_relu("conv2_rgb", rgb)) expected.push_back(row);
    for (const auto& row : conv_relu("conv2_cld", cld)) expected.push_back(row);
    for (const auto& row : hidden) {  // the global feature: mean over the points, repeated
      double mean = 0.0;
      for (double value : row) mean += value / 4.0;
      expected.emplace_back(4, mean);
    }
    ASSERT_EQ(expected.size(), 29u);
    for (int c = 0; c < 29; ++c) {
      for (int n = 0; n < 4; ++n) EXPECT_NEAR(got[b][c][n], expected[c][n], 1e-5) << "b " << b << " c " << c;
    }
  }
}

TEST(DenseFusion, PaperWidthIs1664ForSixtyFourPlusSixtyFour) {
  fusion::DenseFusionFinal final_fusion(fusion::DenseFusionOptions{});
  const auto bound = final_fusion.Bind(Stage("final", 64, 480, 640, 64, 12800));
  ASSERT_TRUE(bound.ok());
  EXPECT_EQ(bound.value().point_channels, 1664);
}

TEST(Concat, IsGatherThenConcatenation) {
  fusion::ConcatFinal concat{fusion::ConcatOptions{}};
  const auto bound = concat.Bind(Stage("final", 3, 2, 3, 2, 4));
  ASSERT_TRUE(bound.ok());
  EXPECT_EQ(bound.value().point_channels, 5);
  const at::Tensor image = torch::randn({1, 3, 2, 3}), points = torch::randn({1, 2, 4});
  nn::NetworkInput input;
  input.choose = torch::tensor({4, 4, 0, 5}, torch::kLong).view({1, 4});
  const at::Tensor fused = concat.Fuse(image, points, input).value().second;
  ASSERT_EQ(fused.sizes(), (std::vector<std::int64_t>{1, 5, 4}));
  EXPECT_TRUE(torch::equal(fused.narrow(1, 3, 2), points));
  EXPECT_TRUE(torch::equal(fused.narrow(1, 0, 3), fusion::GatherPixels(image, input.choose).value()));
  const std::string message = ErrorMessage(concat.Fuse(image, torch::randn({1, 2, 5}), input));
  EXPECT_NE(message.find("point features"), std::string::npos) << message;
}

// --- head ------------------------------------------------------------------------------------------

TEST(KeypointOffsetsHead, ShapesLayoutAndSigmoidRange) {
  torch::manual_seed(8);
  heads::KeypointOffsetsOptions options;
  options.keypoints = 4;
  options.widths = {16, 8};
  const auto head_owner = heads::KeypointOffsetsHead::Create(options).value();
  heads::KeypointOffsetsHead& head = *head_owner;
  ASSERT_TRUE(head.Bind(32, 3).ok());
  head.module()->eval();
  torch::NoGradGuard no_grad;
  const at::Tensor x = torch::randn({2, 32, 10});
  // The reference path (the raw heads, then the reshapes); ForwardFused is compared to it below.
  const auto out = head.head()->ForwardPerBranch(x);
  ASSERT_EQ(out.seg_logits.sizes(), (std::vector<std::int64_t>{2, 3, 10}));
  ASSERT_EQ(out.offsets.sizes(), (std::vector<std::int64_t>{2, 5, 10, 3}));
  ASSERT_EQ(out.confidences.sizes(), (std::vector<std::int64_t>{2, 5, 10}));
  EXPECT_GT(out.confidences.min().item<float>(), 0.0f);
  EXPECT_LT(out.confidences.max().item<float>(), 1.0f);
  // kp-major channels: offsets[b][k][n][c] = raw[b][3k + c][n]; the center is the last row. The
  // raw branches through the same 1×1-convolution path (nn::ForwardSequential; it is compared with
  // torch's convolution in nn_test), so the layout can be compared exactly.
  const at::Tensor kp = nn::ForwardSequential(*head.head()->keypoint_offsets(), x);
  const at::Tensor ctr = nn::ForwardSequential(*head.head()->center_offset(), x);
  const at::Tensor kp_score = nn::ForwardSequential(*head.head()->keypoint_scores(), x);
  const at::Tensor ctr_score = nn::ForwardSequential(*head.head()->center_score(), x);
  auto off = out.offsets.accessor<float, 4>();
  auto conf = out.confidences.accessor<float, 3>();
  auto kpa = kp.accessor<float, 3>();
  auto ctra = ctr.accessor<float, 3>();
  auto kps = kp_score.accessor<float, 3>();
  auto ctrs = ctr_score.accessor<float, 3>();
  for (int b = 0; b < 2; ++b) {
    for (int n = 0; n < 10; ++n) {
      for (int k = 0; k < 4; ++k) {
        for (int c = 0; c < 3; ++c) EXPECT_EQ(off[b][k][n][c], kpa[b][3 * k + c][n]);
        EXPECT_NEAR(conf[b][k][n], 1.0 / (1.0 + std::exp(-kps[b][k][n])), 1e-6);
      }
      for (int c = 0; c < 3; ++c) EXPECT_EQ(off[b][4][n][c], ctra[b][c][n]);
      EXPECT_NEAR(conf[b][4][n], 1.0 / (1.0 + std::exp(-ctrs[b][0][n])), 1e-6);
    }
  }
  EXPECT_EQ(head.Provides(),
            (std::vector<std::string>{"labels", "offsets", "offset_magnitude", "center", "confidence"}));
}

// Random BN statistics and affine parameters, so that folding BN into the convs is exercised.
void RandomiseBatchNorms(torch::nn::Module& module) {
  torch::NoGradGuard no_grad;
  for (const auto& child : module.modules(/*include_self=*/false)) {
    if (auto* bn = child->as<torch::nn::BatchNorm1d>()) {
      bn->running_mean.copy_(torch::randn_like(bn->running_mean));
      bn->running_var.copy_(torch::rand_like(bn->running_var) + 0.5);
      bn->weight.copy_(torch::randn_like(bn->weight));
      bn->bias.copy_(torch::randn_like(bn->bias));
    }
  }
}

void ExpectFusedEqualsPerBranch(const heads::KeypointOffsetsOptions& options, const at::Tensor& x, int classes) {
  const auto head_owner = heads::KeypointOffsetsHead::Create(options).value();
  heads::KeypointOffsetsHead& head = *head_owner;
  ASSERT_TRUE(head.Bind(static_cast<int>(x.size(1)), classes).ok());
  RandomiseBatchNorms(*head.module());
  head.module()->eval();
  torch::NoGradGuard no_grad;
  const auto reference = head.head()->ForwardPerBranch(x);
  const auto fused = head.Forward(x).value();  // eval + no grad: the fused path
  const auto direct = head.head()->ForwardFused(x);
  // float32 GEMMs with other summation orders and BN folded into the weights: relative
  // differences of a few 1e-7, on outputs of magnitude ~1-30.
  const double tolerance = 1e-5 * std::max(1.0, reference.seg_logits.abs().max().item<double>());
  EXPECT_LT(MaxAbsDiff(fused.seg_logits, reference.seg_logits), tolerance);
  EXPECT_LT(MaxAbsDiff(fused.offsets, reference.offsets), tolerance);
  EXPECT_EQ(MaxAbsDiff(fused.offsets, direct.offsets), 0.0);
  ASSERT_EQ(fused.confidences.defined(), reference.confidences.defined());
  if (reference.confidences.defined()) {
    EXPECT_LT(MaxAbsDiff(fused.confidences, reference.confidences), 1e-6);
  }
}

TEST(KeypointOffsetsHead, FusedInferenceEqualsPerBranchOnRandomWeights) {
  torch::manual_seed(21);
  heads::KeypointOffsetsOptions options;
  options.keypoints = 8;
  options.widths = {32, 16, 8};
  // Random features, no constant channels.
  ExpectFusedEqualsPerBranch(options, torch::randn({2, 40, 50}), 7);
  // DenseFusion's layout: per-point channels, then a suffix constant over the points (different per
  // batch item), so layer 0 splits into a GEMM and a matrix-vector product.
  const at::Tensor varying = torch::randn({2, 24, 50});
  const at::Tensor constant = torch::randn({2, 16, 1}).expand({2, 16, 50});
  ExpectFusedEqualsPerBranch(options, at::cat({varying, constant}, 1), 7);
  // Every channel constant; one trunk layer; no trunk at all; without center and confidences.
  ExpectFusedEqualsPerBranch(options, torch::randn({1, 40, 1}).expand({1, 40, 9}).contiguous(), 3);
  options.widths = {12};
  ExpectFusedEqualsPerBranch(options, at::cat({varying, constant}, 1), 4);
  options.widths = {};
  ExpectFusedEqualsPerBranch(options, at::cat({varying, constant}, 1), 4);
  options.widths = {12, 6};
  options.center = false;
  options.confidence = false;
  ExpectFusedEqualsPerBranch(options, at::cat({varying, constant}, 1), 2);
}

TEST(KeypointOffsetsHead, PerHeadWidthsGiveTheLayersAndTheFusedPathStillMatches) {
  torch::manual_seed(23);
  heads::KeypointOffsetsOptions options;
  options.keypoints = 8;
  options.widths = {32, 16, 8};
  options.kp_widths = {32, 16, 12};  // PVN3D's pattern: only the keypoint head's last layer wider
  const auto head_owner = heads::KeypointOffsetsHead::Create(options).value();
  heads::KeypointOffsetsHead& head = *head_owner;
  ASSERT_TRUE(head.Bind(40, 5).ok());
  EXPECT_EQ(head.head()->keypoint_offsets()->ptr(6)->as<torch::nn::Conv1dImpl>()->weight.sizes(),
            (c10::IntArrayRef{12, 16, 1}));
  EXPECT_EQ(head.head()->keypoint_offsets()->ptr(9)->as<torch::nn::Conv1dImpl>()->weight.sizes(),
            (c10::IntArrayRef{24, 12, 1}));
  EXPECT_EQ(head.head()->seg()->ptr(9)->as<torch::nn::Conv1dImpl>()->weight.sizes(), (c10::IntArrayRef{5, 8, 1}));
  EXPECT_EQ(head.head()->keypoint_scores()->ptr(9)->as<torch::nn::Conv1dImpl>()->weight.sizes(),
            (c10::IntArrayRef{8, 8, 1}));
  const at::Tensor varying = torch::randn({2, 24, 50});
  const at::Tensor constant = torch::randn({2, 16, 1}).expand({2, 16, 50});
  const at::Tensor x = at::cat({varying, constant}, 1);
  ExpectFusedEqualsPerBranch(options, x, 5);
  // Other depths per head too (the per-branch fused path), and a head without a trunk.
  options.seg_widths = {20};
  options.ctr_widths = {};
  options.kp_widths = {30, 10, 10, 6};
  ExpectFusedEqualsPerBranch(options, x, 5);
  options.widths = {};
  options.kp_widths = {7};
  ExpectFusedEqualsPerBranch(options, x, 3);
  // Bad per-head widths are named.
  options.ctr_widths = {4, 0};
  const auto bad = heads::KeypointOffsetsHead::Create(options);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message(),
            "head/keypoint_offsets.ctr_widths[1]: 0 is out of range: expected a value >= 1");
}

TEST(KeypointOffsetsHead, TrainingAndGradModeUseThePerBranchPath) {
  torch::manual_seed(22);
  heads::KeypointOffsetsOptions options;
  options.keypoints = 2;
  options.widths = {8, 4};
  const auto head_owner = heads::KeypointOffsetsHead::Create(options).value();
  heads::KeypointOffsetsHead& head = *head_owner;
  ASSERT_TRUE(head.Bind(6, 3).ok());
  RandomiseBatchNorms(*head.module());
  head.module()->eval();
  const at::Tensor x = torch::randn({1, 6, 9});
  const auto with_grad = head.Forward(x).value();  // grad enabled: exactly the per-branch result
  torch::NoGradGuard no_grad;
  EXPECT_EQ(MaxAbsDiff(with_grad.offsets, head.head()->ForwardPerBranch(x).offsets), 0.0);
}

TEST(KeypointOffsetsHead, WithoutCenterAndConfidence) {
  heads::KeypointOffsetsOptions options;
  options.keypoints = 3;
  options.center = false;
  options.confidence = false;
  options.widths = {8};
  const auto head_owner = heads::KeypointOffsetsHead::Create(options).value();
  heads::KeypointOffsetsHead& head = *head_owner;
  ASSERT_TRUE(head.Bind(6, 2).ok());
  const auto out = head.Forward(torch::randn({1, 6, 5})).value();
  EXPECT_EQ(out.offsets.sizes(), (std::vector<std::int64_t>{1, 3, 5, 3}));
  EXPECT_FALSE(out.confidences.defined());
  EXPECT_EQ(head.Provides(), (std::vector<std::string>{"labels", "offsets", "offset_magnitude"}));
  const std::string wrong_width = ErrorMessage(head.Forward(torch::randn({1, 7, 5})));
  EXPECT_NE(wrong_width.find("head/keypoint_offsets: fused features must be B×6×N, got [1, 7, 5]"), std::string::npos)
      << wrong_width;
  heads::KeypointOffsetsOptions bad;
  bad.keypoints = 0;
  EXPECT_EQ(heads::KeypointOffsetsHead::Create(bad).status().code(), util::StatusCode::kInvalidArgument);
}

TEST(KeypointOffsetsHead, GradientsReachEveryParameter) {
  torch::manual_seed(10);
  heads::KeypointOffsetsOptions options;
  options.keypoints = 2;
  options.widths = {8, 4};
  const auto head_owner = heads::KeypointOffsetsHead::Create(options).value();
  heads::KeypointOffsetsHead& head = *head_owner;
  ASSERT_TRUE(head.Bind(6, 3).ok());
  head.module()->train();
  const auto out = head.Forward(torch::randn({2, 6, 9})).value();
  const at::Tensor loss = (out.seg_logits * torch::randn_like(out.seg_logits)).sum() +
                          (out.offsets * torch::randn_like(out.offsets)).sum() +
                          (out.confidences * torch::randn_like(out.confidences)).sum();
  loss.backward();
  for (const auto& item : head.module()->named_parameters()) {
    ASSERT_TRUE(item.value().grad().defined()) << item.key();
    EXPECT_GT(item.value().grad().abs().sum().item<double>(), 0.0) << item.key();
  }
}

TEST(KeypointOffsetsHead, FinalInitGainScalesEveryFinalConvAndOnlyIt) {
  // The same seed with gain 1 (pt_utils' kaiming init) and gain 0.01: every final 1×1 conv's
  // weights are the gain times the reference's, every other parameter is identical.
  heads::KeypointOffsetsOptions reference;
  reference.keypoints = 2;
  reference.widths = {8, 4};
  reference.final_init_gain = 1.0;
  heads::KeypointOffsetsOptions small = reference;
  small.final_init_gain = 0.01;
  torch::manual_seed(3);
  const auto a_owner = heads::KeypointOffsetsHead::Create(reference).value();
  heads::KeypointOffsetsHead& a = *a_owner;
  ASSERT_TRUE(a.Bind(6, 3).ok());
  torch::manual_seed(3);
  const auto b_owner = heads::KeypointOffsetsHead::Create(small).value();
  heads::KeypointOffsetsHead& b = *b_owner;
  ASSERT_TRUE(b.Bind(6, 3).ok());
  const auto pa = a.module()->named_parameters(), pb = b.module()->named_parameters();
  ASSERT_EQ(pa.size(), pb.size());
  int scaled = 0;
  for (const auto& item : pa) {
    const at::Tensor& x = item.value();
    const at::Tensor& y = pb[item.key()];
    const bool final_weight = item.key().find(".6.weight") != std::string::npos;  // widths {8, 4}: layers 0–5, final 6
    if (final_weight) {
      ++scaled;
      EXPECT_TRUE(at::allclose(y, 0.01 * x, 1e-6, 1e-9)) << item.key();
    } else {
      EXPECT_TRUE(at::equal(x, y)) << item.key();
    }
  }
  EXPECT_EQ(scaled, 5);  // seg, kp, ctr, kp score, ctr score
  heads::KeypointOffsetsOptions bad = reference;
  bad.final_init_gain = -1;
  EXPECT_EQ(heads::KeypointOffsetsHead::Create(bad).status().code(), util::StatusCode::kInvalidArgument);
}

// --- through the real plugin loader -------------------------------------------------------------

config::ConfigNode ResolvedParams(const plugin::PluginInfo& info, const std::string& yaml) {
  util::Diagnostics diagnostics;
  const auto node = config::ParseYamlString(yaml, "test.yaml", diagnostics);
  EXPECT_TRUE(node.has_value()) << diagnostics.ToString();
  config::ConfigNode resolved = info.schema->Resolve(*node, "params", nullptr, diagnostics);
  EXPECT_FALSE(diagnostics.has_errors()) << diagnostics.ToString();
  return resolved;
}

TEST(PluginLibraries, RegistryCreatesTheFusionAndHeadPluginsFromTheBuiltLibraries) {
  plugin::Registry registry;
  plugin::Loader loader;
  const std::string folder = POSEVOTE_BUILD_PLUGIN_DIR;
  ASSERT_TRUE(loader.LoadLibrary(folder + "/libposevote_fusion.so", registry).ok());
  ASSERT_TRUE(loader.LoadLibrary(folder + "/libposevote_heads.so", registry).ok());
  EXPECT_EQ(registry.Keys("fusion"), (std::vector<std::string>{"fusion/concat", "fusion/densefusion", "fusion/dftr", "fusion/ffb6d"}));
  EXPECT_EQ(registry.Keys("head"), (std::vector<std::string>{"head/keypoint_offsets"}));

  const plugin::PluginInfo* dftr_info = registry.Find("fusion/dftr");
  ASSERT_NE(dftr_info, nullptr);
  auto block =
      registry.Create<nn::FusionBlock>("fusion/dftr", ResolvedParams(*dftr_info, "dim: 16\nvariant: released\n"));
  ASSERT_TRUE(block.ok()) << block.status().ToString();
  EXPECT_EQ(block.value()->key(), "fusion/dftr");
  ASSERT_TRUE(block.value()->Bind(Stage("ds3", 8, 5, 6, 6, 7)).ok());
  const auto [image, points] =
      block.value()->Fuse(torch::randn({1, 8, 5, 6}), torch::randn({1, 6, 7}), nn::NetworkInput{}).value();
  EXPECT_EQ(image.sizes(), (std::vector<std::int64_t>{1, 8, 5, 6}));
  EXPECT_EQ(points.sizes(), (std::vector<std::int64_t>{1, 6, 7}));

  const plugin::PluginInfo* head_info = registry.Find("head/keypoint_offsets");
  ASSERT_NE(head_info, nullptr);
  auto head = registry.Create<nn::VectorFieldHead>("head/keypoint_offsets", ResolvedParams(*head_info, "{}"));
  ASSERT_TRUE(head.ok()) << head.status().ToString();
  EXPECT_EQ(head.value()->num_keypoints(), 8);
  ASSERT_TRUE(head.value()->Bind(1664, 22).ok());
  EXPECT_GT(CountParameters(*head.value()->module()), 0);
}

}  // namespace
}  // namespace posevote
