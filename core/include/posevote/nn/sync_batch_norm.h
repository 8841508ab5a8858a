// BatchNorm layers whose batch statistics can be synchronised over the ranks of a process group
// (train.sync_batchnorm; issue 19, docs/scale-out.md), with torch.nn.SyncBatchNorm's semantics:
// in training mode each layer all-reduces its per-channel sum, sum of squares and count, so every
// rank normalises with the statistics of the global batch (the running statistics too), and the
// backward all-reduces the gradients of those sums, so the averaged parameter gradients are the
// global batch's. N ranks of batch b then train exactly as one process of batch N·b.
//
// SyncBatchNorm1d / 2d are torch's BatchNorm1d / 2d (the same parameters, buffers, names and
// `as<torch::nn::BatchNorm2d>()`), plain BatchNorm until a BatchNormSync is attached and active:
// every network of posevote builds its BatchNorm layers from these (core, plugins/backbones,
// plugins/fusion, plugins/heads), so that the trainer can synchronise all of them.
//
// Errors: a collective that fails inside a forward or backward (a rank died) cannot be returned
// from there; the layer goes on with its own batch's statistics and BatchNormSync records the
// error, which the caller takes with End() (the trainer returns it for the step).
// Thread-safety: one training thread (the ranks issue the all-reduces in the same order).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "posevote/nn/distributed.h"
#include "posevote/util/status.h"

namespace posevote::nn {

// The synchronisation of one training run: attached to a network's layers, active between
// Begin and End (one step's forward and backward), so that anything else that runs the network
// in training mode on one rank only (BatchNorm recalibration) runs it alone.
class BatchNormSync {
 public:
  explicit BatchNormSync(ProcessGroup& group) : group_(group) {}

  void Begin(const std::string& phase);
  // The first collective error since Begin (the step's), and inactive again.
  util::Status End();
  bool active() const { return active_; }
  bool ok() const { return status_.ok(); }

  // `stats` (float64) summed over the ranks; differentiable: the gradient is summed over the
  // ranks too. After an error, `stats` itself (this rank's own).
  at::Tensor AllReduceSum(const at::Tensor& stats);

  // `values` (float64, contiguous) summed over the ranks in place; left as they are after an
  // error (the first is recorded). `direction`: "forward" or "backward", for the error's phase.
  void SumOverRanks(at::Tensor& values, const char* direction);

 private:
  ProcessGroup& group_;
  std::string phase_;
  bool active_ = false;
  util::Status status_;
};

// The layers' common part: where their synchronisation is (none: plain BatchNorm).
class SyncBatchNormLayer {
 public:
  virtual ~SyncBatchNormLayer() = default;
  BatchNormSync* sync = nullptr;

 protected:
  // Training-mode BatchNorm over the global batch (the statistics through `sync`), updating the
  // running statistics as torch's BatchNorm does.
  static at::Tensor SyncedForward(const at::Tensor& input, const torch::nn::BatchNormOptions& options,
                                  const at::Tensor& weight, const at::Tensor& bias, at::Tensor& running_mean,
                                  at::Tensor& running_var, at::Tensor& num_batches_tracked, BatchNormSync& sync);
};

template <typename Base>
class SyncBatchNormImplBase : public Base, public SyncBatchNormLayer {
 public:
  using Base::Base;
  at::Tensor forward(const at::Tensor& input) {
    if (sync == nullptr || !sync->active() || !this->is_training()) return Base::forward(input);
    this->_check_input_dim(input);
    return SyncedForward(input, this->options, this->weight, this->bias, this->running_mean, this->running_var,
                         this->num_batches_tracked, *sync);
  }
};

class SyncBatchNorm1dImpl : public SyncBatchNormImplBase<torch::nn::BatchNorm1dImpl> {
 public:
  using SyncBatchNormImplBase::SyncBatchNormImplBase;
};
TORCH_MODULE(SyncBatchNorm1d);

class SyncBatchNorm2dImpl : public SyncBatchNormImplBase<torch::nn::BatchNorm2dImpl> {
 public:
  using SyncBatchNormImplBase::SyncBatchNormImplBase;
};
TORCH_MODULE(SyncBatchNorm2d);

// The BatchNorm layers of `root`: how many can synchronise, and the paths of those that cannot
// (plain torch::nn::BatchNorm1d/2d/3d).
struct BatchNormLayers {
  int synchronisable = 0;
  std::vector<std::string> plain;
};
BatchNormLayers FindBatchNormLayers(torch::nn::Module& root);

// Attaches `sync` (nullptr: detaches) to every SyncBatchNorm layer of `root`; the number of
// layers. kInvalidArgument when `sync` is set and `root` has a BatchNorm that cannot synchronise
// (a plain torch::nn::BatchNorm*; named by its path): it would silently use per-rank statistics.
util::Result<int> AttachBatchNormSync(torch::nn::Module& root, BatchNormSync* sync);

}  // namespace posevote::nn
