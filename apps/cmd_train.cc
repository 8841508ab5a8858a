// train: trains the predictor/learned network of a config on a BOP-format dataset's train split
// (core/nn/trainer.h), with a progress bar, a CSV log, a loss-curve PNG and a per-epoch
// validation ADD-S AUC through the config's full pipeline (voter and solver included).
#include <atomic>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "cli_util.h"
#include "commands.h"
#include "experiment.h"
#include "posevote/eval/evaluation.h"
#include "posevote/nn/network.h"
#include "posevote/nn/trainer.h"
#include "posevote/pipeline/experiment.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/util/progress.h"
#include "posevote/util/timer.h"

namespace posevote::apps {

namespace {

namespace fs = std::filesystem;

struct TrainArgs {
  std::string config;
  std::string dataset;
  std::string split = "train";
  std::string out;
  int epochs = 0;  // 0 = the config's train.epochs
  bool resume = false;
  std::string recalibrate_bn;  // weights to recalibrate instead of training
  std::vector<std::string> overrides;
};

std::atomic<bool> g_stop{false};

// ADD-S AUC ("All": the pooled list of every ground-truth instance; a miss counts as +inf) of a
// pipeline over the validation frames: the experiment runner and the one scorer, as eval does.
util::Result<double> ValidationAuc(const pipeline::Pipeline& pipeline, const nn::TrainingSet& frames) {
  if (frames.dataset() == nullptr) return util::FailedPrecondition("validation needs frames of a BOP dataset");
  auto run = pipeline::RunExperiment(pipeline, {}, frames, {}, {});
  if (!run.ok()) return run.status();
  eval::EvaluationOptions options;
  options.vsd = false;
  auto scored = eval::EvaluateBopResults(*frames.dataset(), run.value().voters[0].results,
                                         ScoringOptions(run.value(), 0, frames.objects(), options));
  if (!scored.ok()) return scored.status();
  return scored.value().add_s_auc_all;
}

void WriteLossChart(const fs::path& steps_csv, const fs::path& png) {
  std::ifstream is(steps_csv);
  std::string line;
  std::getline(is, line);
  ChartSeries total{"total", {}, {}}, seg{"2 x seg (focal)", {}, {}}, kp{"kp", {}, {}}, ctr{"ctr", {}, {}};
  while (std::getline(is, line)) {
    std::vector<double> v;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) v.push_back(std::stod(cell));
    if (v.size() < 7) continue;
    for (ChartSeries* s : {&total, &seg, &kp, &ctr}) s->x.push_back(v[1]);
    total.y.push_back(v[3]);
    seg.y.push_back(2 * v[4]);
    kp.y.push_back(v[5]);
    ctr.y.push_back(v[6]);
  }
  if (total.x.empty()) return;
  cv::imwrite(png.string(), DrawLineChart({total, seg, kp, ctr}, "posevote train: loss per step", "step", "loss"));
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
    auto auc = cb.validate(out.string(), 0);
    if (!auc.ok()) {
      std::cerr << "error: validation: " << auc.status().message() << "\n";
      return kExitFailure;
    }
    std::cout << "validation ADD-S AUC " << Fixed(auc.value(), 2) << "\n";
  }
  return kExitOk;
}

int RunTrain(const TrainArgs& args) {
  auto loaded = LoadConfigOrReport(args.config, args.overrides);
  if (!loaded) return kExitUsage;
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

  std::cout << "posevote train: " << train.size() << " training frames, " << val.size() << " validation frames, "
            << train.objects().size() << " objects; " << net->num_parameters() << " parameters; "
            << options.train.epochs << " epochs of " << (train.size() + options.train.batch_size - 1) / options.train.batch_size
            << " steps (batch " << options.train.batch_size << ")\n";
  auto trainer = nn::Trainer::Create(model, options.train, options.preprocess, train, args.out);
  if (!trainer.ok()) {
    std::cerr << "error: " << trainer.status().message() << "\n";
    return kExitFailure;
  }

  nn::TrainerCallbacks cb;
  std::unique_ptr<util::ProgressBar> bar;
  int bar_epoch = 0;
  const std::int64_t per_epoch = (static_cast<std::int64_t>(train.size()) + options.train.batch_size - 1) / options.train.batch_size;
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
    if (e.val_add_s_auc >= 0) std::cout << ", validation ADD-S AUC " << Fixed(e.val_add_s_auc, 2);
    std::cout << ", " << Fixed(e.seconds, 1) << " s" << std::endl;
    WriteLossChart(fs::path(args.out) / "steps.csv", fs::path(args.out) / "loss.png");
  };
  cb.stop_requested = [] { return g_stop.load(); };
  if (val.size() > 0) {
    cb.validate = [&](const std::string& weights, int) -> util::Result<double> {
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
      return ValidationAuc(*composed, val);
    };
  }
  if (!args.recalibrate_bn.empty()) return RecalibrateOnly(args, options.train, options.preprocess, *net, model, train, cb);
  std::signal(SIGINT, [](int) { g_stop = true; });
  auto summary = trainer.value()->Run(args.resume, cb);
  std::signal(SIGINT, SIG_DFL);
  if (!summary.ok()) {
    std::cerr << "error: " << summary.status().message() << "\n";
    return summary.status().code() == util::StatusCode::kAlreadyExists ? kExitUsage : kExitFailure;
  }
  WriteLossChart(fs::path(args.out) / "steps.csv", fs::path(args.out) / "loss.png");
  std::cout << "weights: " << summary.value().last_weights << "\nlog: " << (fs::path(args.out) / "steps.csv").string()
            << ", " << (fs::path(args.out) / "epochs.csv").string() << "\nloss curves: "
            << (fs::path(args.out) / "loss.png").string() << "\n";
  if (g_stop) std::cout << "stopped after an epoch by Ctrl-C; continue with --resume\n";
  return kExitOk;
}

}  // namespace

void AddTrainCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<TrainArgs>();
  CLI::App* cmd = app.add_subcommand("train", "train a config's predictor/learned network on a BOP dataset's train split");
  cmd->add_option("--config", args->config, "pipeline config with predictor/learned and a train: section")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--dataset", args->dataset, "BOP-format dataset root")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--split", args->split, "split folder to train on")->capture_default_str();
  cmd->add_option("--out", args->out, "output folder: checkpoints, logs, loss curves")->required();
  cmd->add_option("--epochs", args->epochs, "epochs in total (overrides train.epochs)")->check(CLI::Range(1, 100000));
  cmd->add_flag("--resume", args->resume, "continue the run in --out from its last checkpoint");
  cmd->add_option("--recalibrate-bn", args->recalibrate_bn,
                  "no training: recompute these weights' BatchNorm statistics over the training split "
                  "(train.bn_recalibration_batches batches), write OUT/recalibrated.pt and validate it")
      ->check(CLI::ExistingFile)
      ->excludes("--resume");
  cmd->add_option("--set", args->overrides, "override a config value (repeatable)")->take_all();
  cmd->callback([args, exit_code] { *exit_code = RunTrain(*args); });
}

}  // namespace posevote::apps
