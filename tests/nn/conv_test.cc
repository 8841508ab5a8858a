// nn::PointwiseConv / Conv / ForwardSequential against torch's own convolution: the values and the
// gradients, on one thread and two (where torch hands 1×1 convolutions to oneDNN), and the
// convolutions that are not plain 1×1 ones left to the module.
#include "posevote/nn/conv.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/nn/modules/activation.h>
#include <torch/nn/modules/batchnorm.h>

#include <vector>

namespace posevote::nn {
namespace {

namespace tnn = torch::nn;

// Max |a − b| relative to max |b|.
double RelativeError(const at::Tensor& a, const at::Tensor& b) {
  return (a - b).abs().max().item<double>() / std::max(1e-12, b.abs().max().item<double>());
}

class ThreadCount : public ::testing::TestWithParam<int> {
 protected:
  void SetUp() override {
    saved_ = at::get_num_threads();
    at::set_num_threads(GetParam());
  }
  void TearDown() override { at::set_num_threads(saved_); }
  int saved_ = 1;
};

TEST_P(ThreadCount, PointwiseConvEqualsTorchsConvolutionWithAndWithoutBias) {
  torch::manual_seed(3);
  for (const std::int64_t batch : {1, 2}) {
    const at::Tensor x2 = at::randn({batch, 24, 37, 5});
    const at::Tensor w2 = at::randn({40, 24, 1, 1});
    const at::Tensor b = at::randn({40});
    EXPECT_LT(RelativeError(PointwiseConv(x2, w2, b), at::conv2d(x2, w2, b)), 1e-5) << batch;
    EXPECT_LT(RelativeError(PointwiseConv(x2, w2, {}), at::conv2d(x2, w2)), 1e-5) << batch;
    const at::Tensor x1 = at::randn({batch, 24, 301});
    const at::Tensor w1 = at::randn({40, 24, 1});
    EXPECT_LT(RelativeError(PointwiseConv(x1, w1, b), at::conv1d(x1, w1, b)), 1e-5) << batch;
    EXPECT_EQ(PointwiseConv(x1, w1, b).sizes(), (std::vector<std::int64_t>{batch, 40, 301}));
  }
}

TEST_P(ThreadCount, ItsGradientsEqualTorchsConvolutions) {
  torch::manual_seed(4);
  const at::Tensor x = at::randn({2, 8, 11, 3}).requires_grad_();
  const at::Tensor w = at::randn({6, 8, 1, 1}).requires_grad_();
  const at::Tensor b = at::randn({6}).requires_grad_();
  const at::Tensor g = at::randn({2, 6, 11, 3});
  const auto ours = torch::autograd::grad({PointwiseConv(x, w, b)}, {x, w, b}, {g});
  const auto torchs = torch::autograd::grad({at::conv2d(x, w, b)}, {x, w, b}, {g});
  for (std::size_t i = 0; i < 3; ++i) EXPECT_LT(RelativeError(ours[i], torchs[i]), 1e-5) << i;
}

TEST_P(ThreadCount, ConvLeavesOtherConvolutionsToTheModuleAndSequentialsMixBoth) {
  torch::manual_seed(5);
  tnn::Conv2d pointwise(tnn::Conv2dOptions(8, 12, 1));
  tnn::Conv2d strided(tnn::Conv2dOptions(8, 12, 1).stride(2).bias(false));
  tnn::Conv2d three(tnn::Conv2dOptions(12, 4, 3).padding(1));
  tnn::Conv1d padded(tnn::Conv1dOptions(8, 5, 1).padding(1));
  const at::Tensor x = at::randn({1, 8, 9, 7});
  EXPECT_LT(RelativeError(Conv(*pointwise, x), pointwise->forward(x)), 1e-5);
  EXPECT_TRUE(Conv(*strided, x).equal(strided->forward(x)));  // the module's own forward
  EXPECT_EQ(Conv(*strided, x).sizes(), (std::vector<std::int64_t>{1, 12, 5, 4}));
  const at::Tensor x1 = at::randn({1, 8, 20});
  EXPECT_TRUE(Conv(*padded, x1).equal(padded->forward(x1)));
  EXPECT_EQ(Conv(*padded, x1).size(2), 22);

  tnn::Sequential seq(pointwise, tnn::BatchNorm2d(12), tnn::ReLU(), three);
  seq->eval();
  EXPECT_LT(RelativeError(ForwardSequential(*seq, x), seq->forward(x)), 1e-5);
}

INSTANTIATE_TEST_SUITE_P(Threads, ThreadCount, ::testing::Values(1, 2));

}  // namespace
}  // namespace posevote::nn
