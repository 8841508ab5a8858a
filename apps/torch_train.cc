// train: trains the predictor/learned network of a config on a BOP-format dataset's train split
// (core/nn/trainer.h), with a progress bar, a CSV log, a loss-curve PNG and a per-epoch
// validation ADD-S AUC through the config's full pipeline (voter and solver included). Part of
// libposevote_cli_torch.so (torch_commands.h); apps/cmd_train.cc registers the command.
#include <atomic>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "cli_util.h"
#include "experiment.h"
#include "posevote/eval/evaluation.h"
#include "posevote/nn/distributed.h"
#include "posevote/nn/network.h"
#include "posevote/nn/trainer.h"
#include "posevote/pipeline/experiment.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/util/progress.h"
#include "posevote/util/timer.h"
#include "torch_commands.h"

namespace posevote::apps {

namespace {

namespace fs = std::filesystem;

std::atomic<bool> g_stop{false};

// The validation figures of a pipeline over the held-out frames: ADD-S AUC ("All": the pooled list
// of every ground-truth instance; a miss counts as +inf), ADD(-S) < 0.1 d and the mean keypoint
// error, from the experiment runner and the one scorer, as eval computes them.
util::Result<nn::ValidationFigures> Validate(const pipeline::Pipeline& pipeline, const nn::TrainingSet& frames) {
  if (frames.dataset() == nullptr) return util::FailedPrecondition("validation needs frames of a BOP dataset");
  auto run = pipeline::RunExperiment(pipeline, {}, frames, {}, {});
  if (!run.ok()) return run.status();
  eval::EvaluationOptions options;
  options.vsd = false;
  auto scored = eval::EvaluateBopResults(*frames.dataset(), run.value().voters[0].results,
                                         ScoringOptions(run.value(), 0, frames.objects(), options));
  if (!scored.ok()) return scored.status();
  nn::ValidationFigures figures;
  figures.add_s_auc = scored.value().add_s_auc_all;
  figures.add_or_adds_01d = 100.0 * scored.value().add_or_adds_accuracy;
  if (scored.value().keypoint_instances > 0) figures.keypoint_error_mm = 1000.0 * scored.value().keypoint_error_mean_m;
  return figures;
}

// Rows of a CSV with a header line, as numbers (rows of fewer than `min_columns` cells skipped).
std::vector<std::vector<double>> ReadNumericCsv(const fs::path& csv, std::size_t min_columns) {
  std::ifstream is(csv);
  std::string line;
  std::getline(is, line);
  std::vector<std::vector<double>> rows;
  while (std::getline(is, line)) {
    std::vector<double> v;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) v.push_back(std::stod(cell));
    if (v.size() >= min_columns) rows.push_back(std::move(v));
  }
  return rows;
}

// loss.png: the loss terms per step (left) and, once an epoch has been validated, the validation
// figures per epoch's last step (right: ADD-S AUC and ADD(-S) < 0.1 d in percent, keypoint error
// in mm).
void WriteLossChart(const fs::path& out_dir) {
  ChartSeries total{"total", {}, {}}, seg{"2 x seg (focal)", {}, {}}, kp{"kp", {}, {}}, ctr{"ctr", {}, {}};
  for (const std::vector<double>& v : ReadNumericCsv(out_dir / "steps.csv", 7)) {
    for (ChartSeries* s : {&total, &seg, &kp, &ctr}) s->x.push_back(v[1]);
    total.y.push_back(v[3]);
    seg.y.push_back(2 * v[4]);
    kp.y.push_back(v[5]);
    ctr.y.push_back(v[6]);
  }
  if (total.x.empty()) return;
  cv::Mat chart = DrawLineChart({total, seg, kp, ctr}, "posevote train: loss per step", "step", "loss");
  ChartSeries auc{"ADD-S AUC", {}, {}}, add{"ADD(-S) < 0.1 d %", {}, {}}, kpe{"keypoint error mm", {}, {}};
  for (const std::vector<double>& v : ReadNumericCsv(out_dir / "metrics.csv", 5)) {
    for (auto [series, value] : {std::pair{&auc, v[2]}, std::pair{&add, v[3]}, std::pair{&kpe, v[4]}}) {
      if (value < 0) continue;
      series->x.push_back(v[1]);
      series->y.push_back(value);
    }
  }
  if (!auc.x.empty()) {
    std::vector<ChartSeries> figures;
    for (ChartSeries* s : {&auc, &add, &kpe}) {
      if (!s->x.empty()) figures.push_back(*s);
    }
    cv::Mat right = DrawLineChart(figures, "validation per epoch", "step", "percent / mm");
    if (right.rows == chart.rows && right.type() == chart.type()) cv::hconcat(chart, right, chart);
  }
  // A chart that cannot be written is a warning: the run itself (checkpoints, CSVs) is intact.
  if (util::Status st = WritePng((out_dir / "loss.png").string(), chart); !st.ok()) {
    std::cerr << "warning: " << st.message() << "\n";
  }
}

// --recalibrate-bn: the weights' BatchNorm statistics recomputed over the training split (no
// training), written to OUT/recalibrated.pt, then the validation AUC of the result.
// train.bn_recalibration_batches >= 1 is checked by RunTrain.
int RecalibrateOnly(const TrainArgs& args, const pipeline::TrainOptions& train_options,
                    const pipeline::PreprocessOptions& preprocess, nn::Network& net, const nn::TrainableModel& model,
                    const nn::TrainingSet& train, const nn::TrainerCallbacks& cb) {
  if (util::Status loaded = net.Load(args.recalibrate_bn); !loaded.ok()) {
    std::cerr << "error: " << loaded.message() << "\n";
    return kExitFailure;
  }
  const util::Stopwatch clock;
  if (util::Status st = nn::RecalibrateBatchNorm(model, train, preprocess, train_options.bn_recalibration_batches,
                                                 train_options.batch_size, static_cast<std::uint64_t>(train_options.seed));
      !st.ok()) {
    std::cerr << "error: " << st.message() << "\n";
    return kExitFailure;
  }
  std::error_code ec;
  fs::create_directories(args.out, ec);
  const fs::path out = fs::path(args.out) / "recalibrated.pt";
  if (util::Status saved = net.Save(out.string()); !saved.ok()) {
    std::cerr << "error: " << saved.message() << "\n";
    return kExitFailure;
  }
  std::cout << "BatchNorm statistics of " << args.recalibrate_bn << " recomputed over "
            << train_options.bn_recalibration_batches << " batches of " << train_options.batch_size << " in "
            << Fixed(clock.ElapsedSeconds(), 1) << " s: " << out.string() << "\n";
  if (cb.validate) {
    auto figures = cb.validate(out.string(), 0);
    if (!figures.ok()) {
      std::cerr << "error: validation: " << figures.status().message() << "\n";
      return kExitFailure;
    }
    std::cout << "validation ADD-S AUC " << Fixed(figures.value().add_s_auc, 2) << ", ADD(-S) < 0.1 d "
              << Fixed(figures.value().add_or_adds_01d, 1) << " %, keypoint error "
              << Fixed(figures.value().keypoint_error_mm, 1) << " mm\n";
  }
  return kExitOk;
}

}  // namespace

int RunTrain(const TrainArgs& args) {
  auto loaded = LoadConfigOrReport(args.config, args.overrides);
  if (!loaded) return kExitUsage;
  // Data-parallel when launched by torchrun or with --dist-url (nn/distributed.h).
  auto dist = nn::ResolveDistributed(args.dist);
  if (!dist.ok()) {
    std::cerr << "error: " << dist.status().message() << "\n";
    return kExitUsage;
  }
  if (dist.value() && !args.recalibrate_bn.empty()) {
    std::cerr << "error: --recalibrate-bn runs in one process (not in a process group)\n";
    return kExitUsage;
  }
  std::unique_ptr<nn::ProcessGroup> group;
  if (dist.value()) {
    auto joined = nn::ProcessGroup::Create(*dist.value());
    if (!joined.ok()) {
      std::cerr << "error: " << joined.status().message() << "\n";
      return kExitFailure;
    }
    group = std::move(joined).value();
  }
  const bool root = group == nullptr || group->is_root();
  pipeline::PipelineOptions options = loaded->options;
  if (options.predictor.type != "predictor/learned") {
    std::cerr << "error: " << args.config << ": predictor.type: train needs predictor/learned, got '"
              << options.predictor.type << "'\n";
    return kExitUsage;
  }
  if (args.epochs > 0) options.train.epochs = args.epochs;
  if (!args.recalibrate_bn.empty() && options.train.bn_recalibration_batches < 1) {
    std::cerr << "error: " << args.config << ": train.bn_recalibration_batches: --recalibrate-bn needs >= 1 batches, got "
              << options.train.bn_recalibration_batches << " (e.g. --set train.bn_recalibration_batches=100)\n";
    return kExitUsage;
  }
  PluginContext& ctx = Plugins();
  nn::SetComponentRegistry(&ctx.registry);

  config::OptionsSchema<nn::NetworkConfig> net_schema;
  nn::AddNetworkSpecs(net_schema);
  const nn::NetworkConfig net_config = net_schema.Read(options.predictor.params);
  if (net_config.num_points != options.preprocess.num_points) {
    std::cerr << "error: " << args.config << ": predictor.params.num_points (" << net_config.num_points
              << ") must equal preprocess.num_points (" << options.preprocess.num_points << ")\n";
    return kExitUsage;
  }
  auto network = nn::Network::Create(net_config, ctx.registry, static_cast<std::uint64_t>(options.train.seed));
  if (!network.ok()) {
    std::cerr << "error: " << args.config << ": predictor: " << network.status().message() << "\n";
    return kExitUsage;
  }
  std::shared_ptr<nn::Network> net = std::move(network).value();

  auto all = nn::TrainingSet::Open(args.dataset, args.split, net->num_keypoints());
  if (!all.ok()) {
    std::cerr << "error: " << all.status().message() << "\n";
    return kExitFailure;
  }
  PrintModelWarnings(all.value().model_reports());
  for (const auto& [obj_id, model] : all.value().objects()) {
    if (obj_id >= net->num_classes()) {
      std::cerr << "error: " << args.config << ": predictor.params.num_classes is " << net->num_classes()
                << ", but the dataset has object id " << obj_id << " (class c is object id c)\n";
      return kExitUsage;
    }
  }
  const std::size_t n = all.value().size();
  const std::size_t num_val = std::min<std::size_t>(static_cast<std::size_t>(options.train.max_val_frames),
                                                    static_cast<std::size_t>(options.train.val_fraction * static_cast<double>(n)));
  const nn::TrainingSet train = all.value().Slice(0, n - num_val);
  const nn::TrainingSet val = all.value().Slice(n - num_val, n);
  if (train.size() == 0) {
    std::cerr << "error: " << args.dataset << ": no training frames left after holding out " << num_val << "\n";
    return kExitFailure;
  }

  nn::TrainableModel model;
  model.module = net->module();
  model.forward = [net](const nn::NetworkInput& in) { return net->Forward(in); };
  model.save = [net](const std::string& path) { return net->Save(path); };
  model.load = [net](const std::string& path) { return net->Load(path); };
  model.num_keypoints = net->num_keypoints();
  model.num_classes = net->num_classes();

  const std::size_t world = group == nullptr ? 1 : static_cast<std::size_t>(group->world_size());
  const std::int64_t per_epoch = static_cast<std::int64_t>(
      ((train.size() + world - 1) / world + options.train.batch_size - 1) / options.train.batch_size);
  if (root) {
    std::cout << "posevote train: " << train.size() << " training frames, " << val.size() << " validation frames, "
              << train.objects().size() << " objects; " << net->num_parameters() << " parameters; "
              << options.train.epochs << " epochs of " << per_epoch << " steps (batch " << options.train.batch_size;
    if (world > 1) std::cout << " per rank × " << world << " ranks = " << world * options.train.batch_size;
    std::cout << ")\n";
  }
  auto trainer = nn::Trainer::Create(model, options.train, options.preprocess, train, args.out, group.get());
  if (!trainer.ok()) {
    std::cerr << "error: " << trainer.status().message() << "\n";
    return kExitFailure;
  }

  nn::TrainerCallbacks cb;
  std::unique_ptr<util::ProgressBar> bar;
  int bar_epoch = 0;
  cb.on_step = [&](const nn::StepRecord& r) {
    if (r.epoch != bar_epoch) {
      bar_epoch = r.epoch;
      bar = std::make_unique<util::ProgressBar>(per_epoch, "epoch " + std::to_string(r.epoch) + "/" +
                                                               std::to_string(options.train.epochs), std::cerr);
    }
    char suffix[160];
    std::snprintf(suffix, sizeof(suffix), "loss %.4f seg %.4f kp %.4f ctr %.4f lr %.2e", r.total, r.seg, r.kp, r.ctr, r.lr);
    const std::int64_t done = r.step - static_cast<std::int64_t>(r.epoch - 1) * per_epoch;
    if (done == per_epoch) {
      bar->Finish(suffix);
    } else {
      bar->Update(done, suffix);
    }
  };
  cb.on_epoch = [&](const nn::EpochRecord& e) {
    std::cout << "epoch " << e.epoch << ": loss " << Fixed(e.total, 4) << " (seg " << Fixed(e.seg, 4) << ", kp "
              << Fixed(e.kp, 4) << ", ctr " << Fixed(e.ctr, 4) << ")";
    if (e.val_add_s_auc >= 0) {
      std::cout << ", validation ADD-S AUC " << Fixed(e.val_add_s_auc, 2) << ", ADD(-S) < 0.1 d "
                << Fixed(e.val_add_or_adds_01d, 1) << " %";
      if (e.val_keypoint_error_mm >= 0) std::cout << ", kp error " << Fixed(e.val_keypoint_error_mm, 1) << " mm";
    }
    std::cout << ", " << Fixed(e.seconds, 1) << " s" << std::endl;
    if (args.profile && e.profile.steps > 0) {
      const nn::StepProfile& p = e.profile;
      const double total = p.data_wait_s + p.forward_s + p.backward_s + p.optimizer_s + p.logging_s;
      const auto share = [&](double s) { return Fixed(total > 0 ? 100.0 * s / total : 0.0, 1) + " %"; };
      std::cout << "  profile: " << p.steps << " steps in " << Fixed(total, 1) << " s, "
                << Fixed(total > 0 ? p.steps / total : 0.0, 2) << " steps/s; per step " << Fixed(1e3 * total / p.steps, 0)
                << " ms: data wait " << share(p.data_wait_s) << ", forward + loss " << share(p.forward_s)
                << ", backward " << share(p.backward_s) << ", optimiser " << share(p.optimizer_s) << ", logging "
                << share(p.logging_s) << std::endl;
    }
    WriteLossChart(fs::path(args.out));
  };
  cb.stop_requested = [] { return g_stop.load(); };
  if (val.size() > 0) {
    cb.validate = [&](const std::string& weights, int) -> util::Result<nn::ValidationFigures> {
      util::Diagnostics diagnostics;
      std::vector<std::string> overrides = args.overrides;
      overrides.push_back("predictor.params.weights=" + fs::absolute(weights).string());
      auto with_weights = pipeline::LoadPipelineConfig(args.config, overrides, ctx.loader, ctx.registry, diagnostics);
      std::unique_ptr<pipeline::Pipeline> composed;
      if (with_weights) composed = pipeline::Pipeline::Compose(with_weights->options, ctx.registry, diagnostics);
      if (composed == nullptr) {
        PrintDiagnostics(diagnostics, std::cerr);
        return util::InvalidArgument("cannot compose the validation pipeline");
      }
      return Validate(*composed, val);
    };
  }
  if (!args.recalibrate_bn.empty()) return RecalibrateOnly(args, options.train, options.preprocess, *net, model, train, cb);
  // Ctrl-C stops after the current epoch; afterwards main's handler (util/interrupt.h) again.
  const auto previous = std::signal(SIGINT, [](int) { g_stop = true; });
  auto summary = trainer.value()->Run(args.resume, cb);
  std::signal(SIGINT, previous);
  if (!summary.ok()) {
    std::cerr << "error: " << summary.status().message() << "\n";
    return summary.status().code() == util::StatusCode::kAlreadyExists ? kExitUsage : kExitFailure;
  }
  if (!root) return kExitOk;  // rank 0 reports the run
  if (group != nullptr && group->gradient_stats().calls > 0) {
    const nn::ProcessGroup::GradientStats& g = group->gradient_stats();
    std::cout << "data-parallel: " << group->world_size() << " ranks; gradient all-reduce " << g.bytes << " bytes in "
              << g.buckets << " bucket" << (g.buckets == 1 ? "" : "s") << " per step, "
              << Fixed(1e3 * g.seconds / static_cast<double>(g.calls), 2) << " ms per step on average over " << g.calls
              << " steps\n";
  }
  WriteLossChart(fs::path(args.out));
  std::cout << "weights: " << summary.value().last_weights << "\nlog: " << (fs::path(args.out) / "steps.csv").string()
            << ", " << (fs::path(args.out) / "epochs.csv").string() << ", "
            << (fs::path(args.out) / "metrics.csv").string() << "\nloss curves: "
            << (fs::path(args.out) / "loss.png").string() << "\n";
  if (g_stop) std::cout << "stopped after an epoch by Ctrl-C; continue with --resume\n";
  return kExitOk;
}

}  // namespace posevote::apps
