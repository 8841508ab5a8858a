#include "posevote/nn/conv.h"

#include <ATen/ATen.h>

#include <vector>

namespace posevote::nn {

at::Tensor PointwiseConv(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias) {
  const std::int64_t batch = x.size(0), in = x.size(1), out = weight.size(0);
  const at::Tensor w = weight.reshape({out, in});
  const at::Tensor flat = x.reshape({batch, in, -1});  // B×C_in×P (a view when x is contiguous)
  at::Tensor y;
  if (batch == 1) {
    y = (bias.defined() ? at::addmm(bias.unsqueeze(1), w, flat[0]) : at::mm(w, flat[0])).unsqueeze(0);
  } else {
    y = at::matmul(w, flat);  // B×C_out×P
    if (bias.defined()) y = y + bias.view({1, out, 1});
  }
  std::vector<std::int64_t> sizes = x.sizes().vec();
  sizes[1] = out;
  return y.view(sizes);
}

namespace {

template <std::size_t D, typename Options>
bool IsPointwise(const Options& o) {
  for (std::size_t i = 0; i < D; ++i) {
    if ((*o.kernel_size())[i] != 1 || (*o.stride())[i] != 1) return false;
  }
  if (o.groups() != 1) return false;
  if (const auto* padding = c10::get_if<torch::ExpandingArray<D>>(&o.padding())) {
    for (std::size_t i = 0; i < D; ++i) {
      if ((**padding)[i] != 0) return false;
    }
  }
  return true;  // kValid or kSame: no padding for a 1×1 kernel
}

}  // namespace

at::Tensor Conv(const torch::nn::Conv1dImpl& conv, const at::Tensor& x) {
  if (IsPointwise<1>(conv.options)) return PointwiseConv(x, conv.weight, conv.bias);
  return const_cast<torch::nn::Conv1dImpl&>(conv).forward(x);
}

at::Tensor Conv(const torch::nn::Conv2dImpl& conv, const at::Tensor& x) {
  if (IsPointwise<2>(conv.options)) return PointwiseConv(x, conv.weight, conv.bias);
  return const_cast<torch::nn::Conv2dImpl&>(conv).forward(x);
}

at::Tensor ForwardSequential(torch::nn::SequentialImpl& sequential, const at::Tensor& x) {
  at::Tensor y = x;
  for (auto& module : sequential) {
    if (const auto* c1 = module.ptr()->as<torch::nn::Conv1dImpl>()) {
      y = Conv(*c1, y);
    } else if (const auto* c2 = module.ptr()->as<torch::nn::Conv2dImpl>()) {
      y = Conv(*c2, y);
    } else {
      y = module.forward<at::Tensor>(y);
    }
  }
  return y;
}

}  // namespace posevote::nn
