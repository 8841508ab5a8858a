#include "posevote/nn/trainer.h"

#include "posevote/nn/batch_norm_layers.h"
#include "posevote/nn/runtime.h"

#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <numeric>
#include <optional>
#include <random>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "posevote/nn/distributed.h"
#include "posevote/nn/input.h"
#include "posevote/nn/loss.h"
#include "posevote/nn/sync_batch_norm.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/util/files.h"
#include "posevote/util/timer.h"

namespace posevote::nn {

namespace fs = std::filesystem;

// ---- TrainingSet ---------------------------------------------------------------------------

// ---- one sample ----------------------------------------------------------------------------

util::Result<Sample> PrepareSample(const TrainingSet& data, std::size_t index, const pipeline::PreprocessOptions& preprocess,
                                   const pipeline::AugmentOptions& augment, bool augment_on, int num_keypoints,
                                   std::uint64_t seed, bool canonical_symmetries) {
  auto frame = data.LoadFrame(index);
  if (!frame.ok()) return frame.status();
  Sample s;
  s.frame = std::move(frame).value();
  if (s.frame.label_map.empty()) {
    return util::FailedPrecondition("frame " + s.frame.frame_id + ": no visible masks (mask_visib/), needed for labels");
  }
  if (augment_on) AugmentFrame(s.frame, augment, seed);
  pipeline::PreprocessOptions pre = preprocess;
  pre.seed = static_cast<int>(seed % 2147483647ULL);
  auto obs = pipeline::PreprocessFrame(s.frame, pre);
  if (!obs.ok()) return util::Status(obs.status().code(), "frame " + s.frame.frame_id + ": " + obs.status().message());
  s.observation = std::move(obs).value();
  auto targets = ComputePointTargets(s.frame, s.observation, data.objects(), num_keypoints, canonical_symmetries);
  if (!targets.ok()) return targets.status();
  s.targets = std::move(targets).value();
  return s;
}

double CyclicLearningRate(std::int64_t step, std::int64_t step_size_up, double base_lr, double max_lr) {
  const double up = static_cast<double>(std::max<std::int64_t>(1, step_size_up));
  const double s = static_cast<double>(std::max<std::int64_t>(0, step));
  const double cycle = std::floor(1.0 + s / (2.0 * up));
  const double x = std::abs(s / up - 2.0 * cycle + 1.0);
  return base_lr + (max_lr - base_lr) * std::max(0.0, 1.0 - x);
}

namespace {

// The model's forward at the run's precision: under bfloat16 autocast for bf16, its outputs then
// back in float32, so that the loss (and the offsets' small differences) is computed as for float32.
util::Result<VectorFieldHead::Output> ForwardAtPrecision(TrainableModel& model, const NetworkInput& input,
                                                        pipeline::TrainPrecision precision) {
  const bool bf16 = precision == pipeline::TrainPrecision::kBf16;
  util::Result<VectorFieldHead::Output> out = [&] {
    const ScopedBf16Autocast autocast(bf16);
    return model.forward(input);
  }();
  if (bf16 && out.ok()) {
    for (at::Tensor* t : {&out->seg_logits, &out->offsets, &out->confidences}) {
      if (t->defined()) *t = t->to(at::kFloat);
    }
  }
  return out;
}

std::uint64_t Mix(std::uint64_t a, std::uint64_t b, std::uint64_t c = 0) {
  // splitmix64 over the combined words: independent streams for (seed, epoch, position).
  std::uint64_t z = a * 0x9E3779B97F4A7C15ULL ^ (b + 0x632BE59BD9B4E5ULL) * 0xBF58476D1CE4E5B9ULL ^ (c + 1) * 0x94D049BB133111EBULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

struct Batch {
  NetworkInput input;
  LossTargets targets;
};

util::Result<Batch> MakeBatch(const std::vector<Sample>& samples, int num_keypoints, int num_classes) {
  std::vector<const pipeline::Observation*> obs;
  std::vector<cv::Mat> rgb;
  for (const Sample& s : samples) {
    obs.push_back(&s.observation);
    rgb.push_back(s.frame.rgb);
  }
  auto input = BuildNetworkInput(obs, rgb);
  if (!input.ok()) return input.status();
  const std::int64_t b = static_cast<std::int64_t>(samples.size());
  const std::int64_t n = samples.front().observation.points.rows();
  const int f = num_keypoints + 1;
  at::Tensor labels = torch::zeros({b, n}, torch::kLong);
  at::Tensor offsets = torch::zeros({b, f, n, 3}, torch::kFloat);
  auto lab = labels.accessor<std::int64_t, 2>();
  float* off = offsets.data_ptr<float>();
  for (std::int64_t i = 0; i < b; ++i) {
    const PointTargets& t = samples[static_cast<std::size_t>(i)].targets;
    if (static_cast<std::int64_t>(t.labels.size()) != n) {
      return util::InvalidArgument("frame " + samples[static_cast<std::size_t>(i)].frame.frame_id +
                                   ": point count differs within the batch");
    }
    for (std::int64_t p = 0; p < n; ++p) {
      const int label = t.labels[static_cast<std::size_t>(p)];
      if (label < 0 || label >= num_classes) {
        return util::InvalidArgument("frame " + samples[static_cast<std::size_t>(i)].frame.frame_id + ": object id " +
                                     std::to_string(label) + " does not fit the network's num_classes " +
                                     std::to_string(num_classes) + " (class c is object id c)");
      }
      lab[i][p] = label;
    }
    for (int k = 0; k < f; ++k) {
      std::copy(t.offsets[k].data(), t.offsets[k].data() + n * 3, off + ((i * f + k) * n) * 3);
    }
  }
  return Batch{std::move(input).value(), {labels, offsets}};
}

// Prepares the batches of one epoch in background threads; Next() hands them out in order.
class EpochLoader {
 public:
  using Job = std::function<util::Result<Batch>(std::size_t batch_index)>;
  EpochLoader(std::size_t num_batches, int threads, int prefetch, Job job)
      : num_batches_(num_batches), prefetch_(static_cast<std::size_t>(std::max(1, prefetch))), job_(std::move(job)) {
    // A thread that cannot be started (std::system_error: no threads or memory left) only
    // leaves fewer workers; with none at all the error goes to the caller.
    for (int t = 0; t < std::max(1, threads); ++t) {
      try {
        workers_.emplace_back([this] { Work(); });
      } catch (const std::exception&) {
        if (workers_.empty()) throw;
        break;
      }
    }
  }
  ~EpochLoader() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& w : workers_) w.join();
  }
  util::Result<Batch> Next() {
    std::unique_lock<std::mutex> lock(mu_);
    const std::size_t want = consumed_;
    cv_.wait(lock, [&] { return ready_.count(want) > 0 || loader_failed_; });
    if (ready_.count(want) == 0) {
      return util::ResourceExhausted("training batch " + std::to_string(want) +
                                     ": out of memory in a loader thread (preparing or queueing a batch)");
    }
    util::Result<Batch> out = std::move(ready_.at(want));
    ready_.erase(want);
    ++consumed_;
    cv_.notify_all();
    return out;
  }

 private:
  void Work() {
    while (true) {
      std::size_t index;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return stop_ || (next_ < num_batches_ && next_ < consumed_ + prefetch_); });
        if (stop_ || next_ >= num_batches_) return;
        index = next_++;
      }
      // Nothing escapes a loader thread (an exception would end the process): a failure becomes
      // the batch's error, and running out of memory even for that sets loader_failed_, which
      // Next() reports.
      try {
        util::Result<Batch> batch = RunJob(index);
        std::lock_guard<std::mutex> lock(mu_);
        ready_.emplace(index, std::move(batch));
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu_);
        loader_failed_ = true;
      }
      cv_.notify_all();
    }
  }
  util::Result<Batch> RunJob(std::size_t index) {
    try {
      return job_(index);
    } catch (const std::bad_alloc&) {
      return util::ResourceExhausted("training batch " + std::to_string(index) +
                                     ": out of memory while a loader thread prepared it");
    } catch (const std::exception& e) {
      return util::Internal("training batch " + std::to_string(index) + ": " + e.what());
    }
  }
  std::size_t num_batches_, prefetch_;
  Job job_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::map<std::size_t, util::Result<Batch>> ready_;
  std::size_t next_ = 0, consumed_ = 0;
  bool stop_ = false;
  bool loader_failed_ = false;
  std::vector<std::thread> workers_;
};

std::string EpochName(int epoch) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "epoch_%04d", epoch);
  return buf;
}

// Flushed and renamed into place, its temporary removed on SIGINT/SIGTERM (util/files.h).
util::Status WriteTextAtomic(const fs::path& path, const std::string& text) { return util::WriteFileAtomically(path, text); }

nlohmann::json EpochJson(const EpochRecord& e) {
  return {{"epoch", e.epoch}, {"step", e.step}, {"total", e.total}, {"seg", e.seg}, {"kp", e.kp}, {"ctr", e.ctr},
          {"val_add_s_auc", e.val_add_s_auc}, {"val_add_or_adds_01d", e.val_add_or_adds_01d},
          {"val_keypoint_error_mm", e.val_keypoint_error_mm}, {"seconds", e.seconds}};
}

constexpr const char* kMetricsHeader = "epoch,step,add_s_auc,add_or_adds_01d_pct,keypoint_error_mm";

std::string MetricsRow(const EpochRecord& e) {
  std::ostringstream os;
  os << e.epoch << "," << e.step << "," << e.val_add_s_auc << "," << e.val_add_or_adds_01d << ","
     << e.val_keypoint_error_mm << "\n";
  return os.str();
}

constexpr const char* kStepsHeader = "epoch,step,lr,total,seg,kp,ctr,grad_norm,seconds";

util::Result<std::string> ReadBytes(const fs::path& path, util::StatusCode missing) {
  std::ifstream is(path, std::ios::binary);
  if (!is) return util::Status(missing, path.string() + ": cannot open");
  std::ostringstream os;
  os << is.rdbuf();
  if (is.bad()) return util::IoError(path.string() + ": cannot read");
  return os.str();
}

}  // namespace

util::Status RecalibrateBatchNorm(const TrainableModel& model, const TrainingSet& data,
                                  const pipeline::PreprocessOptions& preprocess, int batches, int batch_size,
                                  std::uint64_t seed) {
  if (batches < 1 || batch_size < 1) {
    return util::InvalidArgument("BatchNorm recalibration needs batches >= 1 and batch_size >= 1, got " +
                                 std::to_string(batches) + " and " + std::to_string(batch_size));
  }
  if (data.size() == 0) return util::InvalidArgument("BatchNorm recalibration needs at least one frame");
  // Every layer's statistics reset and switched to a cumulative average; `restore` puts each
  // layer's momentum back.
  std::vector<std::function<void()>> restore;
  ForEachBatchNorm(*model.module, [&restore](auto& bn) {
    if (!bn.options.track_running_stats()) return;
    const auto momentum = bn.options.momentum();
    restore.push_back([&bn, momentum] { bn.options.momentum(momentum); });
    bn.reset_running_stats();
    bn.options.momentum(c10::nullopt);  // cumulative average: factor 1 / num_batches_tracked
  });
  const std::size_t total = static_cast<std::size_t>(batches) * static_cast<std::size_t>(batch_size);
  const auto forward_passes = [&]() -> util::Status {
    torch::NoGradGuard no_grad;
    model.module->train();
    for (int b = 0; b < batches; ++b) {
      std::vector<Sample> samples;
      for (int j = 0; j < batch_size; ++j) {
        const std::size_t slot = static_cast<std::size_t>(b) * static_cast<std::size_t>(batch_size) + j;
        const std::size_t index = slot * data.size() / std::max(total, data.size());  // spread, in order
        auto sample = PrepareSample(data, index % data.size(), preprocess, {}, false, model.num_keypoints,
                                    Mix(seed, slot + 1, 0xB4));
        if (!sample.ok()) return sample.status();
        samples.push_back(std::move(sample).value());
      }
      auto batch = MakeBatch(samples, model.num_keypoints, model.num_classes);
      if (!batch.ok()) return batch.status();
      PV_RETURN_IF_ERROR(model.forward(batch.value().input).status());
    }
    return util::Status::Ok();
  };
  const util::Status status = forward_passes();
  for (const auto& r : restore) r();
  return status;
}

// ---- Trainer -------------------------------------------------------------------------------

struct Trainer::Impl {
  TrainableModel model;
  pipeline::TrainOptions options;
  pipeline::PreprocessOptions preprocess;
  const TrainingSet* data = nullptr;
  fs::path out_dir;
  std::unique_ptr<torch::optim::Adam> optimizer;
  std::vector<at::Tensor> parameters;
  ProcessGroup* group = nullptr;  // data-parallel when set (nn/distributed.h)
  // train.sync_batchnorm over a group: attached to the network's layers while the trainer lives.
  std::unique_ptr<BatchNormSync> bn_sync;
  ~Impl() {
    if (bn_sync) (void)AttachBatchNormSync(*model.module, nullptr);
  }

  int world_size() const { return group == nullptr ? 1 : group->world_size(); }
  int rank() const { return group == nullptr ? 0 : group->rank(); }
  // Per rank: its shard of the (padded) epoch in batches of batch_size.
  std::size_t BatchesPerEpoch() const {
    const std::size_t b = static_cast<std::size_t>(options.batch_size);
    const std::size_t w = static_cast<std::size_t>(world_size());
    return ((data->size() + w - 1) / w + b - 1) / b;
  }
  std::vector<std::size_t> EpochOrder(int epoch) const {
    std::vector<std::size_t> order(data->size());
    std::iota(order.begin(), order.end(), 0);
    std::mt19937_64 rng(Mix(static_cast<std::uint64_t>(options.seed), static_cast<std::uint64_t>(epoch), 0xE90C));
    std::shuffle(order.begin(), order.end(), rng);
    return order;
  }
};

Trainer::Trainer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Trainer::~Trainer() = default;

util::Result<std::unique_ptr<Trainer>> Trainer::Create(TrainableModel model, const pipeline::TrainOptions& options,
                                                       const pipeline::PreprocessOptions& preprocess,
                                                       const TrainingSet& data, fs::path out_dir,
                                                       ProcessGroup* group) {
  if (data.size() == 0) return util::InvalidArgument("the training set has no frames");
  if (!model.module || !model.forward || !model.save || !model.load) {
    return util::InvalidArgument("the model needs a module, a forward pass, save and load");
  }
  if (options.max_lr < options.base_lr) return util::InvalidArgument("train.max_lr must be >= train.base_lr");
  if (options.precision == pipeline::TrainPrecision::kBf16) {
    if (const std::string why = Bf16Unavailable(); !why.empty()) {
      return util::FailedPrecondition("train.precision bf16 needs AVX-512 BF16 and oneDNN, but " + why +
                                      "; use train.precision: float32");
    }
  }
  auto impl = std::make_unique<Impl>();
  impl->model = std::move(model);
  impl->options = options;
  impl->preprocess = preprocess;
  impl->data = &data;
  impl->out_dir = std::move(out_dir);
  impl->group = group;
  if (options.sync_batchnorm && group != nullptr && group->world_size() > 1) {
    auto sync = std::make_unique<BatchNormSync>(*group);
    if (auto layers = AttachBatchNormSync(*impl->model.module, sync.get()); !layers.ok()) return layers.status();
    impl->bn_sync = std::move(sync);
  }
  for (const auto& p : impl->model.module->parameters()) {
    if (p.requires_grad()) impl->parameters.push_back(p);
  }
  impl->optimizer = std::make_unique<torch::optim::Adam>(
      impl->parameters, torch::optim::AdamOptions(options.base_lr).weight_decay(options.weight_decay));
  return std::unique_ptr<Trainer>(new Trainer(std::move(impl)));
}

util::Result<TrainSummary> Trainer::Run(bool resume, const TrainerCallbacks& callbacks) {
  Impl& m = *impl_;
  const pipeline::TrainOptions& opt = m.options;
  const fs::path ckpt_dir = m.out_dir / "checkpoints";
  const fs::path state_path = m.out_dir / "trainer_state.json";
  const fs::path steps_path = m.out_dir / "steps.csv";
  const fs::path epochs_path = m.out_dir / "epochs.csv";
  const fs::path metrics_path = m.out_dir / "metrics.csv";
  // Data-parallel (m.group): only rank 0 touches out_dir; the others get rank 0's files from it.
  const bool root = m.rank() == 0;
  const auto root_file = [&](const fs::path& path, util::StatusCode missing) -> util::Result<std::string> {
    util::Result<std::string> bytes = root ? ReadBytes(path, missing) : std::string();
    if (m.group == nullptr) return bytes;
    return m.group->ShareFromRoot(bytes, "resume: reading rank 0's " + path.filename().string());
  };
  std::error_code ec;
  if (root) fs::create_directories(ckpt_dir, ec);
  if (ec) return util::IoError(ckpt_dir.string() + ": cannot create: " + ec.message());

  const std::int64_t per_epoch = static_cast<std::int64_t>(m.BatchesPerEpoch());
  const std::int64_t total_steps = per_epoch * opt.epochs;
  const std::int64_t step_size_up = std::max<std::int64_t>(1, total_steps / (2 * opt.lr_cycles));

  TrainSummary summary;
  int start_epoch = 1;
  std::int64_t step = 0;
  if (resume) {
    auto state_text = root_file(state_path, util::StatusCode::kNotFound);
    if (!state_text.ok()) {
      if (state_text.status().code() != util::StatusCode::kNotFound) return state_text.status();
      return util::NotFound(state_path.string() + ": no trainer state to resume from");
    }
    nlohmann::json state;
    try {
      state = nlohmann::json::parse(state_text.value());
      start_epoch = state.at("epoch").get<int>() + 1;
      step = state.at("step").get<std::int64_t>();
      for (const auto& e : state.at("history")) {
        EpochRecord r;
        r.epoch = e.at("epoch").get<int>();
        r.total = e.at("total").get<double>();
        r.seg = e.at("seg").get<double>();
        r.kp = e.at("kp").get<double>();
        r.ctr = e.at("ctr").get<double>();
        r.val_add_s_auc = e.at("val_add_s_auc").get<double>();
        // Runs written before metrics.csv existed lack these: -1 (not measured).
        r.step = e.value("step", static_cast<std::int64_t>(0));
        r.val_add_or_adds_01d = e.value("val_add_or_adds_01d", -1.0);
        r.val_keypoint_error_mm = e.value("val_keypoint_error_mm", -1.0);
        r.seconds = e.at("seconds").get<double>();
        summary.epochs.push_back(r);
      }
    } catch (const std::exception& e) {
      return util::ParseError(state_path.string() + ": " + e.what());
    }
    if (state.value("seed", -1) != opt.seed) {
      return util::InvalidArgument(state_path.string() + ": seed: the run used " + std::to_string(state.value("seed", -1)) +
                                   ", the config says " + std::to_string(opt.seed));
    }
    // Another world size: the epochs carry over, the steps are counted in the new layout's.
    if (state.value("world_size", 1) != m.world_size()) step = static_cast<std::int64_t>(start_epoch - 1) * per_epoch;
    if (step != static_cast<std::int64_t>(start_epoch - 1) * per_epoch) {
      return util::InvalidArgument(state_path.string() + ": step " + std::to_string(step) + " does not match epoch " +
                                   std::to_string(start_epoch - 1) + " with " + std::to_string(per_epoch) +
                                   " steps per epoch (batch size or dataset changed)");
    }
    const fs::path weights = ckpt_dir / (EpochName(start_epoch - 1) + ".pt");
    if (root) PV_RETURN_IF_ERROR(m.model.load(weights.string()));  // the others: broadcast below
    const fs::path optim_path = ckpt_dir / (EpochName(start_epoch - 1) + ".optim.pt");
    auto optim_bytes = root_file(optim_path, util::StatusCode::kIoError);
    if (!optim_bytes.ok()) return optim_bytes.status();
    try {
      std::istringstream optim_stream(optim_bytes.value());
      torch::load(*m.optimizer, optim_stream);
    } catch (const std::exception& e) {
      return util::IoError(optim_path.string() + ": " + e.what());
    }
    summary.last_weights = weights.string();
  }
  if (resume && root) {
    // Drop the step rows of an interrupted epoch (they are trained again).
    std::ifstream steps_in(steps_path);
    std::string line, kept;
    std::getline(steps_in, line);
    kept = std::string(kStepsHeader) + "\n";
    while (std::getline(steps_in, line)) {
      std::istringstream fields(line);
      std::string e_s, s_s;
      std::getline(fields, e_s, ',');
      std::getline(fields, s_s, ',');
      if (!s_s.empty() && std::stoll(s_s) <= step) kept += line + "\n";
    }
    steps_in.close();
    PV_RETURN_IF_ERROR(WriteTextAtomic(steps_path, kept));
  } else if (root) {
    if (fs::exists(state_path)) {
      return util::Status(util::StatusCode::kAlreadyExists,
                          state_path.string() + ": a previous run is there; pass --resume or choose another --out");
    }
    PV_RETURN_IF_ERROR(WriteTextAtomic(steps_path, std::string(kStepsHeader) + "\n"));
    PV_RETURN_IF_ERROR(WriteTextAtomic(epochs_path, "epoch,total,seg,kp,ctr,val_add_s_auc,seconds\n"));
  }
  // metrics.csv is rewritten from the history (so a resumed run keeps exactly its validated epochs).
  const auto write_metrics = [&]() {
    std::string text = std::string(kMetricsHeader) + "\n";
    for (const EpochRecord& e : summary.epochs) {
      if (e.val_add_s_auc >= 0) text += MetricsRow(e);
    }
    return root ? WriteTextAtomic(metrics_path, text) : util::Status::Ok();
  };
  PV_RETURN_IF_ERROR(write_metrics());
  summary.first_epoch = start_epoch;
  if (m.group != nullptr) {
    PV_RETURN_IF_ERROR(m.group->BroadcastModule(*m.model.module, "start: broadcasting rank 0's parameters and buffers"));
  }

  std::ofstream steps_csv;
  if (root) steps_csv.open(steps_path, std::ios::app);
  const util::Stopwatch run_clock;
  for (int epoch = start_epoch; epoch <= opt.epochs; ++epoch) {
    const util::Stopwatch epoch_clock;
    const std::vector<std::size_t> order = m.EpochOrder(epoch);
    // This rank's positions in the (padded) order; a sample's seeds are functions of its position.
    const std::vector<std::size_t> positions = ShardPositions(order.size(), m.world_size(), m.rank());
    const std::size_t bsz = static_cast<std::size_t>(opt.batch_size);
    const int k = m.model.num_keypoints;
    const int num_classes = m.model.num_classes;
    EpochLoader loader(static_cast<std::size_t>(per_epoch), opt.loader_threads, opt.prefetch,
                       [&, epoch](std::size_t b) -> util::Result<Batch> {
                         std::vector<Sample> samples;
                         for (std::size_t i = b * bsz; i < std::min(positions.size(), (b + 1) * bsz); ++i) {
                           const std::size_t j = positions[i];
                           const std::uint64_t seed = Mix(static_cast<std::uint64_t>(opt.seed),
                                                          static_cast<std::uint64_t>(epoch), j + 1);
                           auto s = PrepareSample(*m.data, order[j % order.size()], m.preprocess, opt.augment, true,
                                                  k, seed, opt.canonical_symmetric_targets);
                           if (!s.ok()) return s.status();
                           samples.push_back(std::move(s).value());
                         }
                         return MakeBatch(samples, k, num_classes);
                       });
    m.model.module->train();
    EpochRecord record;
    record.epoch = epoch;
    for (std::int64_t b = 0; b < per_epoch; ++b) {
      util::Stopwatch phase;  // the step's phases, for EpochRecord::profile (posevote train --profile)
      const auto lap = [&phase](double& into) {
        into += phase.ElapsedSeconds();
        phase.Restart();
      };
      auto batch = loader.Next();
      if (!batch.ok()) return batch.status();
      lap(record.profile.data_wait_s);
      const double lr = CyclicLearningRate(step, step_size_up, opt.base_lr, opt.max_lr);
      for (auto& group : m.optimizer->param_groups()) static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
      torch::manual_seed(Mix(static_cast<std::uint64_t>(opt.seed), static_cast<std::uint64_t>(step),
                             0x57E9 + static_cast<std::uint64_t>(m.rank())));
      const std::string where = "epoch " + std::to_string(epoch) + " step " + std::to_string(step + 1);
      if (m.bn_sync) m.bn_sync->Begin(where);
      util::Result<VectorFieldHead::Output> out = ForwardAtPrecision(m.model, batch.value().input, opt.precision);
      if (m.bn_sync && !m.bn_sync->ok()) return m.bn_sync->End();
      if (!out.ok()) return util::Status(out.status().code(), where + ": " + out.status().message());
      const LossTerms terms = ComputeLoss(*out, batch.value().targets, opt.loss);
      double total = terms.total.item<double>();
      double seg = terms.seg.item<double>(), kp = terms.kp.item<double>(), ctr = terms.ctr.item<double>();
      lap(record.profile.forward_s);
      at::Tensor backward_loss = terms.total;
      if (m.group != nullptr) {
        // The global batch's losses (seg: mean of the ranks' means; kp, ctr: sums over the batch),
        // on every rank, so that a non-finite loss stops all of them.
        at::Tensor sums = torch::tensor({seg, kp, ctr}, torch::kFloat64);
        PV_RETURN_IF_ERROR(m.group->AllReduceSum(sums, where + ": all-reduce of the losses"));
        seg = sums[0].item<double>() / m.world_size(), kp = sums[1].item<double>(), ctr = sums[2].item<double>();
        total = opt.loss.seg_weight * seg + opt.loss.kp_weight * kp + opt.loss.ctr_weight * ctr;
        // Gradients are averaged over the ranks: the batch-summed terms count N times here.
        backward_loss = terms.total + (m.world_size() - 1) * (opt.loss.kp_weight * terms.kp + opt.loss.ctr_weight * terms.ctr);
      }
      if (!std::isfinite(total)) {
        return util::Internal("epoch " + std::to_string(epoch) + " step " + std::to_string(step + 1) +
                              ": the loss is not finite (" + std::to_string(total) + "); lower train.max_lr");
      }
      m.optimizer->zero_grad();
      backward_loss.backward();
      if (m.bn_sync) PV_RETURN_IF_ERROR(m.bn_sync->End());
      if (m.group != nullptr) {
        PV_RETURN_IF_ERROR(m.group->AllReduceMeanGradients(m.parameters, where + ": all-reduce of the gradients"));
      }
      lap(record.profile.backward_s);
      const double max_norm = opt.clip_grad_norm > 0 ? opt.clip_grad_norm : std::numeric_limits<double>::infinity();
      const double grad_norm = torch::nn::utils::clip_grad_norm_(m.parameters, max_norm);
      m.optimizer->step();
      lap(record.profile.optimizer_s);
      ++step;

      StepRecord r;
      r.epoch = epoch;
      r.step = step;
      r.total_steps = total_steps;
      r.lr = lr;
      r.total = total;
      r.seg = seg;
      r.kp = kp;
      r.ctr = ctr;
      r.grad_norm = grad_norm;
      r.seconds = run_clock.ElapsedSeconds();
      steps_csv << r.epoch << "," << r.step << "," << r.lr << "," << r.total << "," << r.seg << "," << r.kp << ","
                << r.ctr << "," << r.grad_norm << "," << r.seconds << "\n";
      record.total += r.total;
      record.seg += r.seg;
      record.kp += r.kp;
      record.ctr += r.ctr;
      if (callbacks.on_step && root) callbacks.on_step(r);
      lap(record.profile.logging_s);
      ++record.profile.steps;
    }
    steps_csv.flush();
    const double n = static_cast<double>(per_epoch);
    record.total /= n, record.seg /= n, record.kp /= n, record.ctr /= n;
    if (!root) {  // the others wait for rank 0's checkpoint and validation, then go on or stop
      auto go = m.group->ShareFromRoot(std::string(), "end of epoch " + std::to_string(epoch) +
                                                          " (waiting for rank 0's checkpoint and validation)");
      if (!go.ok()) return go.status();
      record.step = step;
      summary.epochs.push_back(record);
      if (go.value() == "stop") break;
      continue;
    }

    if (opt.bn_recalibration_batches > 0) {
      const std::uint64_t seed = Mix(static_cast<std::uint64_t>(opt.seed), static_cast<std::uint64_t>(epoch), 0xB4);
      PV_RETURN_IF_ERROR(RecalibrateBatchNorm(m.model, *m.data, m.preprocess, opt.bn_recalibration_batches,
                                              opt.batch_size, seed));
    }
    // Checkpoint, then validation on the saved weights.
    const fs::path weights = ckpt_dir / (EpochName(epoch) + ".pt");
    PV_RETURN_IF_ERROR(m.model.save(weights.string()));
    const fs::path optimizer_path = ckpt_dir / (EpochName(epoch) + ".optim.pt");
    std::ostringstream optimizer_bytes;
    try {
      torch::save(*m.optimizer, optimizer_bytes);
    } catch (const std::exception& e) {
      return util::IoError(optimizer_path.string() + ": " + e.what());
    }
    PV_RETURN_IF_ERROR(util::WriteFileAtomically(optimizer_path, optimizer_bytes.str()));
    PV_RETURN_IF_ERROR(m.model.save((m.out_dir / "last.pt").string()));  // atomic too, unlike a copy
    summary.last_weights = weights.string();
    if (callbacks.validate) {
      auto figures = callbacks.validate(weights.string(), epoch);
      if (!figures.ok()) {
        return util::Status(figures.status().code(),
                            "validation after epoch " + std::to_string(epoch) + ": " + figures.status().message());
      }
      record.val_add_s_auc = figures.value().add_s_auc;
      record.val_add_or_adds_01d = figures.value().add_or_adds_01d;
      record.val_keypoint_error_mm = figures.value().keypoint_error_mm;
      m.model.module->train();
    }
    record.step = step;
    record.seconds = epoch_clock.ElapsedSeconds();
    summary.epochs.push_back(record);
    PV_RETURN_IF_ERROR(write_metrics());
    {
      std::ofstream os(epochs_path, std::ios::app);
      os << record.epoch << "," << record.total << "," << record.seg << "," << record.kp << "," << record.ctr << ","
         << record.val_add_s_auc << "," << record.seconds << "\n";
    }
    nlohmann::json state = {{"epoch", epoch}, {"step", step}, {"seed", opt.seed}, {"total_steps", total_steps},
                            {"world_size", m.world_size()}, {"weights", weights.string()}};
    state["history"] = nlohmann::json::array();
    for (const EpochRecord& e : summary.epochs) state["history"].push_back(EpochJson(e));
    PV_RETURN_IF_ERROR(WriteTextAtomic(state_path, state.dump(2) + "\n"));
    if (callbacks.on_epoch) callbacks.on_epoch(record);
    const bool stop = callbacks.stop_requested && callbacks.stop_requested();
    if (m.group != nullptr) {
      PV_RETURN_IF_ERROR(m.group->ShareFromRoot(std::string(stop ? "stop" : "go"),
                                                "end of epoch " + std::to_string(epoch)).status());
    }
    if (stop) break;
  }
  return summary;
}

}  // namespace posevote::nn
