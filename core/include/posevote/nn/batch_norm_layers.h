// Visiting a network's BatchNorm layers: torch's BatchNorm1d/2d/3d (nn::SyncBatchNorm1d/2d among
// them, nn/sync_batch_norm.h), for the trainer's recalibration and predictor/learned's
// `batchnorm: frame`.
#pragma once

#include <torch/nn/module.h>
#include <torch/nn/modules/batchnorm.h>

namespace posevote::nn {

// Calls fn(layer) for every BatchNorm1d/2d/3d layer of `root` (root included), in modules()
// order, with the layer as its own Impl type (fn is generic: `[](auto& bn) {...}`). The number of
// layers.
template <typename Fn>
int ForEachBatchNorm(torch::nn::Module& root, Fn&& fn) {
  int layers = 0;
  for (const auto& m : root.modules(/*include_self=*/true)) {
    if (auto* b1 = m->as<torch::nn::BatchNorm1dImpl>()) {
      fn(*b1);
    } else if (auto* b2 = m->as<torch::nn::BatchNorm2dImpl>()) {
      fn(*b2);
    } else if (auto* b3 = m->as<torch::nn::BatchNorm3dImpl>()) {
      fn(*b3);
    } else {
      continue;
    }
    ++layers;
  }
  return layers;
}

}  // namespace posevote::nn
