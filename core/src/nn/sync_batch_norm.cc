#include "posevote/nn/sync_batch_norm.h"

#include <algorithm>
#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

// torch's BatchNormImplBase<D, ...>::pretty_print is defined in libtorch's batchnorm.cpp but not
// exported; a class derived from BatchNorm1d/2dImpl needs it (its construction vtables name the
// base's). The same definition, instantiated here for the two bases the layers have.
namespace torch::nn {
template <size_t D, typename Derived>
void BatchNormImplBase<D, Derived>::pretty_print(std::ostream& stream) const {
  stream << std::boolalpha << "torch::nn::BatchNorm" << D << "d(" << this->options.num_features() << ", "
         << "eps=" << this->options.eps() << ", momentum=";
  if (this->options.momentum().has_value()) {
    stream << this->options.momentum().value();
  } else {
    stream << "None";
  }
  stream << ", affine=" << this->options.affine() << ", track_running_stats=" << this->options.track_running_stats()
         << ")";
}
template void BatchNormImplBase<1, BatchNorm1dImpl>::pretty_print(std::ostream& stream) const;
template void BatchNormImplBase<2, BatchNorm2dImpl>::pretty_print(std::ostream& stream) const;
}  // namespace torch::nn

namespace posevote::nn {

namespace {

// A sum over the ranks as an autograd function: forward and backward both all-reduce (the
// gradient of a sum over the ranks with respect to each rank's term is the sum of the ranks'
// gradients of the global value). The sync is passed through the context as its address.
class AllReduceSumFunction : public torch::autograd::Function<AllReduceSumFunction> {
 public:
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& stats, BatchNormSync* sync) {
    ctx->saved_data["sync"] = static_cast<std::int64_t>(reinterpret_cast<std::intptr_t>(sync));
    at::Tensor sum = stats.clone();
    sync->SumOverRanks(sum, "forward");
    return sum;
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    auto* sync = reinterpret_cast<BatchNormSync*>(static_cast<std::intptr_t>(ctx->saved_data["sync"].toInt()));
    at::Tensor g = grads[0].contiguous().clone();
    sync->SumOverRanks(g, "backward");
    return {g, at::Tensor()};
  }
};

}  // namespace

void BatchNormSync::Begin(const std::string& phase) {
  phase_ = phase;
  status_ = util::Status::Ok();
  active_ = true;
}

util::Status BatchNormSync::End() {
  active_ = false;
  util::Status st = status_;
  status_ = util::Status::Ok();
  return st;
}

void BatchNormSync::SumOverRanks(at::Tensor& values, const char* direction) {
  torch::NoGradGuard no_grad;
  if (!status_.ok()) return;  // after a failed collective the group is broken: this rank's own values
  status_ = group_.AllReduceSum(values, phase_ + ": synchronising BatchNorm statistics (" + direction + ")");
}

at::Tensor BatchNormSync::AllReduceSum(const at::Tensor& stats) { return AllReduceSumFunction::apply(stats, this); }

at::Tensor SyncBatchNormLayer::SyncedForward(const at::Tensor& input, const torch::nn::BatchNormOptions& options,
                                             const at::Tensor& weight, const at::Tensor& bias,
                                             at::Tensor& running_mean, at::Tensor& running_var,
                                             at::Tensor& num_batches_tracked, BatchNormSync& sync) {
  const std::int64_t channels = input.size(1);
  std::vector<std::int64_t> dims;
  for (std::int64_t d = 0; d < input.dim(); ++d) {
    if (d != 1) dims.push_back(d);
  }
  // This rank's per-channel sum, sum of squares and count (accumulated in float64), then the
  // global batch's: one all-reduce of 2C + 1 numbers.
  const at::Tensor sum = input.sum(dims, false, at::kDouble);
  const at::Tensor squares = input.square().sum(dims, false, at::kDouble);
  const at::Tensor count = torch::full({1}, static_cast<double>(input.numel() / std::max<std::int64_t>(1, channels)),
                                       torch::TensorOptions().dtype(at::kDouble));
  const at::Tensor global = sync.AllReduceSum(torch::cat({sum, squares, count}));
  const double n = global[2 * channels].item<double>();
  TORCH_CHECK(n > 1, "Expected more than 1 value per channel when training, got input size ", input.sizes());
  const at::Tensor mean = global.narrow(0, 0, channels) / n;
  const at::Tensor var = (global.narrow(0, channels, channels) / n - mean.square()).clamp_min(0);  // biased
  at::Tensor scale = (var + options.eps()).rsqrt();
  if (options.affine()) scale = scale * weight.to(at::kDouble);
  std::vector<std::int64_t> shape(static_cast<std::size_t>(input.dim()), 1);
  shape[1] = channels;
  at::Tensor out = (input - mean.to(input.scalar_type()).view(shape)) * scale.to(input.scalar_type()).view(shape);
  if (options.affine()) out = out + bias.view(shape);

  if (options.track_running_stats()) {  // as torch's BatchNorm: momentum, or the cumulative average
    torch::NoGradGuard no_grad;
    double factor = options.momentum().value_or(0.0);
    if (num_batches_tracked.defined()) {
      num_batches_tracked += 1;
      if (!options.momentum().has_value()) factor = 1.0 / num_batches_tracked.item<double>();
    }
    const at::Tensor unbiased = var * (n / (n - 1));
    running_mean.mul_(1 - factor).add_(mean.to(running_mean.scalar_type()), factor);
    running_var.mul_(1 - factor).add_(unbiased.to(running_var.scalar_type()), factor);
  }
  return out;
}

BatchNormLayers FindBatchNormLayers(torch::nn::Module& root) {
  BatchNormLayers found;
  for (const auto& item : root.named_modules("", /*include_self=*/true)) {
    torch::nn::Module& m = *item.value();
    if (dynamic_cast<SyncBatchNormLayer*>(&m) != nullptr) {
      ++found.synchronisable;
    } else if (m.as<torch::nn::BatchNorm1dImpl>() != nullptr || m.as<torch::nn::BatchNorm2dImpl>() != nullptr ||
               m.as<torch::nn::BatchNorm3dImpl>() != nullptr) {
      found.plain.push_back(item.key().empty() ? "(the network itself)" : item.key());
    }
  }
  return found;
}

util::Result<int> AttachBatchNormSync(torch::nn::Module& root, BatchNormSync* sync) {
  if (sync != nullptr) {
    if (const BatchNormLayers found = FindBatchNormLayers(root); !found.plain.empty()) {
      return util::InvalidArgument("train.sync_batchnorm: the network's BatchNorm layer " + found.plain.front() +
                                   " is a plain torch BatchNorm, which cannot synchronise its statistics (build it "
                                   "as nn::SyncBatchNorm1d/2d, posevote/nn/sync_batch_norm.h)");
    }
  }
  int layers = 0;
  for (const auto& m : root.modules(/*include_self=*/true)) {
    if (auto* layer = dynamic_cast<SyncBatchNormLayer*>(m.get())) {
      layer->sync = sync;
      ++layers;
    }
  }
  return layers;
}

}  // namespace posevote::nn
