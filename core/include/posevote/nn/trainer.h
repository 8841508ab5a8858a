// Training of a learned field predictor (issue 7; docs/references.md §2.4, §3.10).
//
//   data:   the frames of a BOP-format split (TrainingSet), each loaded with its visible masks,
//           augmented (nn/targets.h AugmentFrame), preprocessed with the config's preprocess
//           section (pipeline::PreprocessFrame, sampling seed per sample), turned into targets
//           (ComputePointTargets) and batched (BuildNetworkInput), all in a pool of background
//           loader threads while the main thread steps;
//   step:   forward → ComputeLoss (nn/loss.h) → backward → global-norm gradient clipping → Adam;
//           the learning rate follows a triangular CyclicLR between base_lr and max_lr, stepped
//           once per batch (step_size_up = total steps / (2·lr_cycles));
//   epoch:  a checkpoint (weights in the model's own format plus the optimiser state), then a
//           validation pass through a caller-supplied function (the app runs the real pipeline:
//           predictor/learned with the just-saved weights, voter, solver) that returns ADD-S AUC.
//
// Determinism: the frame order of epoch e is a shuffle seeded by (seed, e); the augmentation and
// sampling seed of a sample by (seed, e, position); torch's RNG is re-seeded by (seed, step)
// before every step. The loader threads only prepare data, and batches are consumed in order, so
// the run does not depend on thread timing: the same seed gives the same losses, and a run
// resumed from the checkpoint of epoch e continues exactly as the uninterrupted run.
//
// Files under `out_dir`:
//   checkpoints/epoch_NNNN.pt        weights (TrainableModel::save)
//   checkpoints/epoch_NNNN.optim.pt  Adam state (torch::save)
//   last.pt                          a copy of the latest weights
//   trainer_state.json               {"epoch", "step", "seed", "total_steps", "history": [...]}
//   steps.csv                        one row per step: epoch, step, lr, total, seg, kp, ctr, grad_norm, seconds
//   epochs.csv                       one row per epoch: mean losses, validation AUC, seconds
//   metrics.csv                      one row per validated epoch: epoch, step, ADD-S AUC,
//                                    ADD(-S) < 0.1 d (%), mean keypoint error (mm)
//
// Thread-safety: a Trainer is used by one thread; it owns its loader threads.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "posevote/io/bop.h"
#include "posevote/nn/interfaces.h"
#include "posevote/nn/targets.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace torch::nn {
class Module;
}  // namespace torch::nn

namespace posevote::nn {

class ProcessGroup;  // nn/distributed.h

// The frames the trainer reads: a split of a BOP dataset (pipeline/dataset.h), torch-free.
using TrainingSet = pipeline::SplitSource;

// What the trainer trains: a torch module tree and its forward pass, plus how its weights are
// written and read (for nn::Network: Network::Save / Load, the file predictor/learned reads).
struct TrainableModel {
  std::shared_ptr<torch::nn::Module> module;
  // The forward pass; an error (Network::Forward's) stops training with that Status.
  std::function<util::Result<VectorFieldHead::Output>(const NetworkInput&)> forward;
  std::function<util::Status(const std::string& path)> save;
  std::function<util::Status(const std::string& path)> load;
  int num_keypoints = 8;   // K (the head also predicts the center)
  int num_classes = 2;     // segmentation classes; class c is object id c, 0 = background
};

// One optimiser step, as logged.
struct StepRecord {
  int epoch = 0;            // 1-based
  std::int64_t step = 0;    // 1-based, over the whole run
  std::int64_t total_steps = 0;
  double lr = 0;
  double total = 0, seg = 0, kp = 0, ctr = 0;  // seg/kp/ctr unweighted
  double grad_norm = 0;     // before clipping
  double seconds = 0;       // wall time since the start of this run (not counting resumed time)
};

// What validation measures on the held-out frames (every figure from eval::EvaluateBopResults).
struct ValidationFigures {
  double add_s_auc = -1;          // ADD-S AUC "All", percent
  double add_or_adds_01d = -1;    // ADD(-S) < 0.1 d, percent of the instances
  double keypoint_error_mm = -1;  // mean keypoint error of the estimates assigned on ADD-S (mm)
};

// Where an epoch's training steps spent their wall time (seconds, summed over the steps).
struct StepProfile {
  std::int64_t steps = 0;
  double data_wait_s = 0;   // waiting for the loader's next batch (load, augment, preprocess, targets)
  double forward_s = 0;     // forward pass and loss (and, distributed, nothing else)
  double backward_s = 0;    // backward pass (and, distributed, the gradient all-reduce)
  double optimizer_s = 0;   // gradient clipping and the Adam step
  double logging_s = 0;     // steps.csv and the progress callback
};

struct EpochRecord {
  int epoch = 0;
  std::int64_t step = 0;                       // the last step of the epoch
  double total = 0, seg = 0, kp = 0, ctr = 0;  // means over the epoch's steps
  double val_add_s_auc = -1;                   // -1 when there was no validation
  double val_add_or_adds_01d = -1;             // -1 when there was no validation
  double val_keypoint_error_mm = -1;           // -1 when there was no validation (or no keypoint scored)
  double seconds = 0;                          // epoch wall time (training + validation)
  StepProfile profile;                         // this run's steps of the epoch (not kept across --resume)
};

struct TrainerCallbacks {
  std::function<void(const StepRecord&)> on_step;      // after every step (progress bar)
  std::function<void(const EpochRecord&)> on_epoch;    // after validation
  // Validation: the weights just saved → the held-out figures. Empty = no validation.
  std::function<util::Result<ValidationFigures>(const std::string& weights_path, int epoch)> validate;
  // Checked after each epoch's checkpoint: true ends the run there (resumable), e.g. on Ctrl-C.
  std::function<bool()> stop_requested;
};

struct TrainSummary {
  std::vector<EpochRecord> epochs;  // every epoch so far, resumed ones included
  std::string last_weights;         // path of the latest weights
  int first_epoch = 1;              // the first epoch this run trained
};

// The data path of one sample (exposed for tests): load, augment (when `augment`), preprocess
// with `preprocess` (its seed replaced by `seed`), targets.
struct Sample {
  pipeline::Frame frame;
  pipeline::Observation observation;
  PointTargets targets;
};
util::Result<Sample> PrepareSample(const TrainingSet& data, std::size_t index, const pipeline::PreprocessOptions& preprocess,
                                   const pipeline::AugmentOptions& augment, bool augment_on, int num_keypoints,
                                   std::uint64_t seed, bool canonical_symmetries = false);

// The learning rate of a triangular CyclicLR at `step` (0-based): base + (max − base)·max(0, 1 − |s/up − 2c − 1|)
// with c = floor(1 + s/(2·up)) − 1 (PyTorch's CyclicLR, mode "triangular").
double CyclicLearningRate(std::int64_t step, std::int64_t step_size_up, double base_lr, double max_lr);

// Precise BatchNorm: resets the running mean and variance of every torch BatchNorm1d/2d/3d
// under model.module and recomputes them as the plain (cumulative) average over `batches`
// forward passes in train mode without gradients, on the un-augmented frames spread evenly over
// `data` (batch_size each, the training batch size, so that the per-batch statistics are those
// training normalised with). Each layer's momentum is restored afterwards; the module is left in
// train mode. Training's exponential running averages at momentum 0.1 follow the last ~10
// batches, which at batch 2 makes evaluation swing from checkpoint to checkpoint. Errors: a
// frame that fails to load or preprocess (the statistics are then those of the batches before
// it); kInvalidArgument for batches or batch_size < 1 or an empty `data`.
util::Status RecalibrateBatchNorm(const TrainableModel& model, const TrainingSet& data,
                                  const pipeline::PreprocessOptions& preprocess, int batches, int batch_size,
                                  std::uint64_t seed);

class Trainer {
 public:
  // `data` must outlive the trainer. Errors: kInvalidArgument for an empty training set or a
  // model without module/forward/save/load.
  //
  // With a `group` (nn/distributed.h; it must outlive the trainer), data-parallel training (DDP
  // semantics, docs/scale-out.md): rank 0's parameters and buffers (after --resume: the
  // checkpoint's) are broadcast at the start; each epoch's shuffled order is the same on every
  // rank and rank r takes positions r, r + N, ... of it padded to a multiple of N (ShardPositions),
  // batch_size per rank, each sample seeded by its position (not the rank); the gradients are
  // averaged over the ranks in buckets before clipping and Adam. The loss's kp/ctr terms are sums
  // over the batch (the seg term a mean), so each rank scales them by N before backward: the
  // averaged gradient is then that of the N·batch_size global batch. Logged losses are the global
  // batch's. Only rank 0 writes under out_dir, calls on_step/on_epoch/validate and decides
  // stop_requested; torch's RNG (dropout) is seeded per (step, rank). BatchNorm sees per-rank
  // batches, unless options.sync_batchnorm: then every layer's statistics are the global batch's
  // (nn/sync_batch_norm.h; kInvalidArgument at Create when the network has a BatchNorm that cannot
  // synchronise), and N ranks of batch_size train as one process of N·batch_size. Resuming works with another world size (the epoch's step count and
  // learning-rate schedule are then those of the new one).
  static util::Result<std::unique_ptr<Trainer>> Create(TrainableModel model, const pipeline::TrainOptions& options,
                                                       const pipeline::PreprocessOptions& preprocess,
                                                       const TrainingSet& data, std::filesystem::path out_dir,
                                                       ProcessGroup* group = nullptr);
  ~Trainer();

  // Trains up to options.epochs (total, counting resumed epochs). With `resume`, continues from
  // out_dir/trainer_state.json (weights and optimiser of its last epoch); without, out_dir must
  // not hold a previous run (kAlreadyExists, so that a run is never overwritten by accident).
  // Errors: a sample that fails to load or preprocess (naming the frame), a non-finite loss
  // (kInternal, naming the step), checkpoint I/O.
  util::Result<TrainSummary> Run(bool resume, const TrainerCallbacks& callbacks = {});

 private:
  struct Impl;
  explicit Trainer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace posevote::nn
