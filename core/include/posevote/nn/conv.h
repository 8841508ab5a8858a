// 1×1 convolutions as one matrix product, whatever torch's thread count.
//
// torch 1.13's convolution (ConvParams::use_mkldnn) hands a 1×1 convolution to oneDNN as soon as
// its intra-op pool has more than one thread, and oneDNN then copies the input, the weights and
// the output between torch's plain layout and its own blocked one on every call: time, and extra
// buffers that raise a forward's peak memory (docs/benchmarks.md, "Thread policy"). On one thread
// torch computes the same convolution as one GEMM on the plain layout. Conv does that on any
// thread count: the same values up to the order of the sums, no copies, the GEMM on OpenBLAS.
//
// Plugins call these instead of a Conv1d/Conv2d module's forward (or a Sequential's, when it holds
// such convolutions); the modules, their parameters and state_dict keys stay as they are.
#pragma once

#include <ATen/Tensor.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/conv.h>

namespace posevote::nn {

// x: B×C_in×(any spatial sizes); weight: C_out×C_in×1[×1]; bias: C_out or undefined. Equals
// at::conv1d/conv2d(x, weight, bias) with unit stride, no padding and one group.
at::Tensor PointwiseConv(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias);

// conv's forward, through PointwiseConv when it is a plain 1×1 convolution (kernel 1, stride 1,
// no padding, one group); any other convolution through the module's own forward.
at::Tensor Conv(const torch::nn::Conv1dImpl& conv, const at::Tensor& x);
at::Tensor Conv(const torch::nn::Conv2dImpl& conv, const at::Tensor& x);

// A Sequential of tensor-to-tensor modules, each Conv1d/Conv2d through Conv, the others through
// their own forward.
at::Tensor ForwardSequential(torch::nn::SequentialImpl& sequential, const at::Tensor& x);

}  // namespace posevote::nn
