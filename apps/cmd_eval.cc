// eval: scores a BOP'19 results CSV against a BOP dataset split (eval/evaluation.h): a
// per-object table and totals on the terminal, a JSON file with every figure, and a PNG of the
// accuracy–threshold curve behind the YCB-Video AUC (docs/metrics.md).
//
// The estimates come from one of two sources, both scored by ScoreAndReport:
//   --results FILE.csv   a BOP'19 results CSV (any method's; bop_toolkit's format);
//   --config FILE        posevote runs that pipeline end to end over the split (progress bar),
//                        writes its estimates as a BOP'19 CSV (OUT/posevote-CONFIG_DATASET-SPLIT.csv,
//                        the file name bop_toolkit's scripts parse; or --csv FILE), scores them,
//                        and reports the per-stage time (preprocess, predict, mask_filter, vote,
//                        solve, refine) mean and p95 over the frames.
#include <cctype>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "cli_util.h"
#include "commands.h"
#include "experiment.h"
#include "posevote/eval/evaluation.h"
#include "posevote/io/bop.h"
#include "posevote/io/results.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/util/progress.h"

namespace posevote::apps {

namespace {

struct EvalArgs {
  std::string dataset;
  std::string split = "test";
  std::string results;
  std::string config;                  // --config: run this pipeline instead of reading --results
  std::vector<std::string> overrides;  // --set, with --config
  std::string csv;                     // --config: where the estimates go (default under --out)
  int max_frames = 0;                  // --config: at most N images (0 = all)
  int keypoints = 8;                   // --config: keypoints per object without a keypoints file
  std::string json;
  std::string out = "posevote-eval";
  std::string models_dir;  // empty: models_eval when it has models_info.json, else models
  std::string targets = "test_targets_bop19.json";
  std::vector<int> symmetric;
  bool no_vsd = false;
  int threads = 0;
};

// +∞ (a missed instance) as JSON null.
nlohmann::json Number(double value) { return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(); }

nlohmann::json AverageRecallJson(const eval::AverageRecall& ar) {
  return {{"thresholds", ar.thresholds}, {"recalls", ar.recalls}, {"mean", ar.mean}};
}

nlohmann::json ReportJson(const EvalArgs& args, const std::string& models_dir, const eval::EvaluationOptions& options,
                          const eval::EvaluationReport& report, const eval::AccuracyCurve& add_s_curve,
                          const eval::AccuracyCurve& add_or_adds_curve) {
  nlohmann::json vsd = nlohmann::json::array();
  for (std::size_t k = 0; k < report.bop.vsd.size(); ++k) {
    nlohmann::json tau = AverageRecallJson(report.bop.vsd[k]);
    tau["tau"] = options.vsd_options.taus[k];
    vsd.push_back(tau);
  }
  nlohmann::json objects = nlohmann::json::array();
  for (const eval::ObjectEvaluation& o : report.objects) {
    nlohmann::json vsd_recalls = nlohmann::json::array();
    for (const eval::AverageRecall& tau : report.bop.vsd) {
      const auto it = tau.per_object_recalls.find(o.obj_id);
      vsd_recalls.push_back(it == tau.per_object_recalls.end() ? std::vector<double>{} : it->second);
    }
    auto recalls = [&](const eval::AverageRecall& ar) {
      const auto it = ar.per_object_recalls.find(o.obj_id);
      return it == ar.per_object_recalls.end() ? std::vector<double>{} : it->second;
    };
    objects.push_back({{"obj_id", o.obj_id},
                       {"symmetric", o.symmetric},
                       {"diameter_m", o.diameter_m},
                       {"instances", o.instances},
                       {"estimates", o.estimates},
                       {"add_s_auc", o.add_s_auc},
                       {"add_or_adds_auc", o.add_or_adds_auc},
                       {"add_or_adds_accuracy_01d", o.add_or_adds_accuracy},
                       {"ar_vsd", o.ar_vsd},
                       {"ar_mssd", o.ar_mssd},
                       {"ar_mspd", o.ar_mspd},
                       {"ar", o.ar},
                       {"vsd_recalls", vsd_recalls},
                       {"mssd_recalls", recalls(report.bop.mssd)},
                       {"mspd_recalls", recalls(report.bop.mspd)}});
  }
  nlohmann::json instances = nlohmann::json::array();
  for (const eval::InstanceScore& s : report.instance_scores) {
    instances.push_back({{"scene_id", s.scene_id},
                         {"im_id", s.im_id},
                         {"obj_id", s.obj_id},
                         {"gt_id", s.gt_id},
                         {"visib_fract", s.visib_fract},
                         {"add_s_m", Number(s.add_s_m)},
                         {"add_or_adds_m", Number(s.add_or_adds_m)},
                         {"add_or_adds_correct", s.add_or_adds_correct}});
  }
  return {{"dataset", args.dataset},
          {"split", args.split},
          {"results", args.results},
          {"models_dir", models_dir},
          {"targets", report.targets_from_file ? args.targets : "every GT instance (no targets file)"},
          {"options",
           {{"symmetric_obj_ids", report.symmetric_obj_ids},
            {"vsd", report.vsd_computed},
            {"vsd_delta_m", options.vsd_options.delta_m},
            {"vsd_taus", options.vsd_options.taus},
            {"max_sym_disc_step", options.max_sym_disc_step},
            {"auc_max_threshold_m", options.auc_max_threshold_m}}},
          {"counts",
           {{"images", report.images},
            {"targets", report.targets},
            {"instances", report.instances},
            {"results_read", report.results_read},
            {"results_scored", report.results_scored},
            {"results_unused", report.results_unused}}},
          {"totals",
           {{"add_s_auc_all", report.add_s_auc_all},
            {"add_s_auc_average", report.add_s_auc_average},
            {"add_or_adds_auc_all", report.add_or_adds_auc_all},
            {"add_or_adds_auc_average", report.add_or_adds_auc_average},
            {"add_or_adds_accuracy_01d", report.add_or_adds_accuracy},
            {"ar_vsd", report.bop.ar_vsd},
            {"ar_mssd", report.bop.ar_mssd},
            {"ar_mspd", report.bop.ar_mspd},
            {"ar", report.bop.ar}}},
          {"bop",
           {{"vsd", vsd}, {"mssd", AverageRecallJson(report.bop.mssd)}, {"mspd", AverageRecallJson(report.bop.mspd)}}},
          {"objects", objects},
          {"curve",
           {{"thresholds_m", add_s_curve.thresholds_m},
            {"add_s_accuracy", add_s_curve.accuracy},
            {"add_or_adds_accuracy", add_or_adds_curve.accuracy}}},
          {"instances", instances}};
}

// Scores `results`, prints the table and writes the JSON and the PNG. Shared by every source of
// results (a CSV now; the pipeline run of `--config` later).
int ScoreAndReport(const EvalArgs& args, const io::BopDataset& dataset, const std::string& models_dir,
                   const std::vector<io::BopResult>& results, const nlohmann::json& run_info = nullptr,
                   const std::vector<std::pair<int, int>>& images = {}) {
  eval::EvaluationOptions options;
  options.images = images;
  options.targets_file = args.targets;
  options.symmetric_obj_ids = args.symmetric;
  options.vsd = !args.no_vsd;
  options.num_threads = args.threads;
  auto evaluated = eval::EvaluateBopResults(dataset, results, options);
  if (!evaluated.ok()) {
    std::cerr << "error: " << evaluated.status().message() << "\n";
    return kExitFailure;
  }
  const eval::EvaluationReport& report = evaluated.value();

  std::cout << "eval: " << args.dataset << " split " << args.split << " (" << models_dir << "): " << report.images
            << " images, " << report.targets << " targets, " << report.instances << " instances"
            << (report.targets_from_file ? " from " + args.targets : " (no targets file: every GT instance)")
            << "\n      " << report.results_read << " estimates read, " << report.results_scored << " scored, "
            << report.results_unused << " not scored (beyond inst_count, or not a target)\n\n";
  std::vector<std::vector<std::string>> rows;
  auto vsd_cell = [&](double ar) { return report.vsd_computed ? Fixed(100 * ar, 1) : std::string("-"); };
  for (const eval::ObjectEvaluation& o : report.objects) {
    rows.push_back({std::to_string(o.obj_id), o.symmetric ? "yes" : "no", std::to_string(o.instances),
                    Fixed(o.add_s_auc, 2), Fixed(o.add_or_adds_auc, 2), Fixed(100 * o.add_or_adds_accuracy, 2),
                    vsd_cell(o.ar_vsd), Fixed(100 * o.ar_mssd, 1), Fixed(100 * o.ar_mspd, 1), Fixed(100 * o.ar, 1)});
  }
  rows.push_back({"all (pooled)", "", std::to_string(report.instances), Fixed(report.add_s_auc_all, 2),
                  Fixed(report.add_or_adds_auc_all, 2), Fixed(100 * report.add_or_adds_accuracy, 2),
                  vsd_cell(report.bop.ar_vsd), Fixed(100 * report.bop.ar_mssd, 1), Fixed(100 * report.bop.ar_mspd, 1),
                  Fixed(100 * report.bop.ar, 1)});
  double mean_vsd = 0, mean_mssd = 0, mean_mspd = 0, mean_ar = 0, mean_acc = 0;
  int counted = 0;
  for (const eval::ObjectEvaluation& o : report.objects) {
    if (o.instances == 0) continue;
    ++counted;
    mean_vsd += o.ar_vsd;
    mean_mssd += o.ar_mssd;
    mean_mspd += o.ar_mspd;
    mean_ar += o.ar;
    mean_acc += o.add_or_adds_accuracy;
  }
  if (counted > 0) {
    const double c = counted;
    rows.push_back({"average (per object)", "", "", Fixed(report.add_s_auc_average, 2),
                    Fixed(report.add_or_adds_auc_average, 2), Fixed(100 * mean_acc / c, 2), vsd_cell(mean_vsd / c),
                    Fixed(100 * mean_mssd / c, 1), Fixed(100 * mean_mspd / c, 1), Fixed(100 * mean_ar / c, 1)});
  }
  std::cout << FormatTable({"obj", "sym", "inst", "ADD-S AUC", "ADD(-S) AUC", "ADD(-S)<0.1d %", "AR_VSD %", "AR_MSSD %",
                            "AR_MSPD %", "AR %"},
                           rows);
  std::cout << "\nBOP'19 (pooled): AR = " << Fixed(report.bop.ar, 4) << " = mean(AR_VSD "
            << (report.vsd_computed ? Fixed(report.bop.ar_vsd, 4) : std::string("not computed")) << ", AR_MSSD "
            << Fixed(report.bop.ar_mssd, 4) << ", AR_MSPD " << Fixed(report.bop.ar_mspd, 4) << ")\n";

  std::vector<double> add_s, add_or_adds;
  for (const eval::InstanceScore& s : report.instance_scores) {
    add_s.push_back(s.add_s_m);
    add_or_adds.push_back(s.add_or_adds_m);
  }
  const eval::AccuracyCurve add_s_curve = eval::ComputeAccuracyCurve(add_s, options.auc_max_threshold_m);
  const eval::AccuracyCurve add_or_adds_curve = eval::ComputeAccuracyCurve(add_or_adds, options.auc_max_threshold_m);

  std::error_code ec;
  std::filesystem::create_directories(args.out, ec);
  const std::string json_path = args.json.empty() ? args.out + "/eval.json" : args.json;
  {
    std::ofstream json_file(json_path);
    nlohmann::json j = ReportJson(args, models_dir, options, report, add_s_curve, add_or_adds_curve);
    if (!run_info.is_null()) j["run"] = run_info;
    json_file << j.dump(2) << "\n";
    if (!json_file.good()) {
      std::cerr << "error: " << json_path << ": cannot be written\n";
      return kExitFailure;
    }
  }
  std::vector<ChartSeries> series(2);
  series[0].name = "ADD-S";
  series[1].name = "ADD(-S)";
  for (std::size_t i = 0; i < add_s_curve.thresholds_m.size(); ++i) {
    for (ChartSeries& s : series) s.x.push_back(100 * add_s_curve.thresholds_m[i]);  // cm
    series[0].y.push_back(100 * add_s_curve.accuracy[i]);
    series[1].y.push_back(100 * add_or_adds_curve.accuracy[i]);
  }
  const std::string png_path = args.out + "/accuracy_threshold.png";
  const std::string title = "accuracy vs threshold (AUC: ADD-S " + Fixed(report.add_s_auc_all, 2) + ", ADD(-S) " +
                            Fixed(report.add_or_adds_auc_all, 2) + ")";
  if (!cv::imwrite(png_path, DrawLineChart(series, title, "threshold (cm)", "accuracy (%)"))) {
    std::cerr << "error: " << png_path << ": cannot be written\n";
    return kExitFailure;
  }
  std::cout << "\nwrote " << json_path << ", " << png_path << "\n";
  return kExitOk;
}

// Letters and digits only: bop_toolkit splits a results file name METHOD_DATASET-SPLIT.csv at
// '_' and '-'.
std::string FileNameWord(const std::string& text) {
  std::string word;
  for (char c : text) {
    if (std::isalnum(static_cast<unsigned char>(c))) word += c;
  }
  return word.empty() ? "x" : word;
}

// --config: the pipeline over every image of the split → BOP'19 results, written as CSV, with
// the per-stage times in `run_info`.
util::Result<std::vector<io::BopResult>> RunPipelineOverSplit(const EvalArgs& args, const io::BopDataset& dataset,
                                                              nlohmann::json& run_info,
                                                              std::vector<std::pair<int, int>>& scored_images) {
  namespace fs = std::filesystem;
  auto pipeline = ComposePipelineOrReport(args.config, args.overrides);
  if (pipeline == nullptr) return util::InvalidArgument(args.config + ": the pipeline cannot be composed (see above)");
  auto objects = pipeline::LoadObjectModels(fs::path(args.dataset) / "models", args.keypoints);
  if (!objects.ok()) return objects.status();
  auto images = SplitImages(dataset, args.max_frames);
  if (!images.ok()) return images.status();
  if (args.max_frames > 0) scored_images = images.value();  // score only what ran
  std::vector<io::BopResult> results;
  StageTimes stage_times;
  int failed_frames = 0;
  std::string first_failure;
  util::ProgressBar bar(static_cast<std::int64_t>(images.value().size()), "eval " + args.split, std::cerr);
  for (std::size_t i = 0; i < images.value().size(); ++i) {
    const auto [scene_id, im_id] = images.value()[i];
    io::BopFrameOptions frame_options;
    frame_options.masks_visib = true;  // predictor/oracle reads the label map; a network does not
    auto bop_frame = dataset.LoadFrame(scene_id, im_id, frame_options);
    if (!bop_frame.ok()) return bop_frame.status();
    auto run = RunExperimentFrame(*pipeline, {}, pipeline::ToFrame(bop_frame.value()), objects.value());
    if (!run.ok()) {
      // A frame the pipeline refuses (no object found, say) has no estimates: its instances
      // count as misses, as in bop_toolkit.
      if (failed_frames++ == 0) first_failure = run.status().ToString();
    } else {
      stage_times.Add(run.value().stages_ms);
      for (const pipeline::PoseEstimate& p : run.value().poses[0]) {
        if (!p.status.ok()) continue;
        io::BopResult r;
        r.scene_id = scene_id;
        r.im_id = im_id;
        r.obj_id = p.obj_id;
        r.score = p.score;
        r.cam_from_obj = p.cam_from_obj;
        r.time_s = run.value().total_ms / 1000.0;
        results.push_back(r);
      }
    }
    bar.Update(static_cast<std::int64_t>(i + 1));
  }
  bar.Finish();
  const std::string csv = !args.csv.empty() ? args.csv
                                             : (fs::path(args.out) / ("posevote-" + FileNameWord(fs::path(args.config).stem().string()) + "_" +
                                                                      FileNameWord(fs::path(args.dataset).filename().string()) + "-" +
                                                                      FileNameWord(args.split) + ".csv"))
                                                   .string();
  std::error_code ec;
  if (fs::path(csv).has_parent_path()) fs::create_directories(fs::path(csv).parent_path(), ec);
  PV_RETURN_IF_ERROR(io::WriteBopResults(csv, results));
  nlohmann::json stages = nlohmann::json::object();
  for (const StageTimes::Stat& s : stage_times.Stats()) {
    stages[s.stage] = {{"mean", s.mean_ms}, {"p95", s.p95_ms}, {"frames", s.frames}};
  }
  run_info = {{"config", args.config},   {"overrides", args.overrides}, {"csv", csv},
              {"frames", images.value().size()}, {"failed_frames", failed_frames}, {"first_failure", first_failure},
              {"estimates", results.size()},
              {"stage_ms", stages}};
  std::cout << "eval: ran " << args.config << " over " << images.value().size() << " images of " << args.dataset << "/"
            << args.split << " (" << failed_frames << " refused by the pipeline"
            << (failed_frames > 0 ? "; the first: " + first_failure : std::string()) << "): " << results.size()
            << " estimates written to " << csv << "\n"
            << "per-stage time (ms): " << stage_times.Line() << "\n\n";
  return results;
}

int RunEval(const EvalArgs& args) {
  if (args.results.empty() == args.config.empty()) {
    std::cerr << "error: eval: give either --results FILE.csv (score a results file) or --config FILE (run a "
                 "pipeline over the split and score it)\n";
    return kExitUsage;
  }
  if (args.config.empty() && (!args.overrides.empty() || !args.csv.empty() || args.max_frames != 0)) {
    std::cerr << "error: eval: --set, --csv and --max-frames belong to --config\n";
    return kExitUsage;
  }
  std::string models_dir = args.models_dir;
  if (models_dir.empty()) {
    models_dir = std::filesystem::exists(std::filesystem::path(args.dataset) / "models_eval" / "models_info.json")
                     ? "models_eval"
                     : "models";
  }
  io::BopDatasetOptions dataset_options;
  dataset_options.split = args.split;
  dataset_options.models_dir = models_dir;
  auto dataset = io::BopDataset::Open(args.dataset, dataset_options);
  if (!dataset.ok()) {
    std::cerr << "error: " << dataset.status().message() << "\n";
    return kExitFailure;
  }
  if (!args.config.empty()) {
    nlohmann::json run_info;
    std::vector<std::pair<int, int>> scored_images;
    auto results = RunPipelineOverSplit(args, dataset.value(), run_info, scored_images);
    if (!results.ok()) {
      std::cerr << "error: " << results.status().message() << "\n";
      return results.status().code() == util::StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
    }
    return ScoreAndReport(args, dataset.value(), models_dir, results.value(), run_info, scored_images);
  }
  auto results = io::ReadBopResults(args.results);
  if (!results.ok()) {
    std::cerr << "error: " << results.status().message() << "\n";
    return kExitFailure;
  }
  return ScoreAndReport(args, dataset.value(), models_dir, results.value());
}

}  // namespace

void AddEvalCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* cmd =
      app.add_subcommand("eval", "score a pipeline (--config) or BOP'19 results (--results) on a BOP dataset split (ADD(-S) AUC, VSD/MSSD/MSPD AR)");
  cmd->add_option("--dataset", args->dataset, "BOP dataset root")->required();
  cmd->add_option("--split", args->split, "split folder under the root")->capture_default_str();
  cmd->add_option("--results", args->results, "BOP'19 results CSV (scene_id,im_id,obj_id,score,R,t,time)");
  cmd->add_option("--config", args->config, "run this pipeline config over the split and score its estimates")
      ->check(CLI::ExistingFile);
  cmd->add_option("--set", args->overrides, "with --config: override a config value (repeatable)")->take_all();
  cmd->add_option("--csv", args->csv, "with --config: the BOP'19 CSV to write (default OUT/posevote-CONFIG_DATASET-SPLIT.csv)");
  cmd->add_option("--max-frames", args->max_frames, "with --config: at most N images of the split (0 = all)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--keypoints", args->keypoints, "with --config: keypoints per object without a keypoints file")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--json", args->json, "JSON output file (default OUT/eval.json)");
  cmd->add_option("--out", args->out, "output folder (JSON, accuracy_threshold.png)")->capture_default_str();
  cmd->add_option("--models-dir", args->models_dir, "models folder (default models_eval when present, else models)");
  cmd->add_option("--targets", args->targets, "targets file under the root (missing: every GT instance)")
      ->capture_default_str();
  cmd->add_option("--symmetric", args->symmetric,
                  "object ids scored with ADD-S in ADD(-S), comma-separated (default: those with symmetries in "
                  "models_info.json; YCB-Video papers: 13,16,19,20,21)")
      ->delimiter(',');
  cmd->add_flag("--no-vsd", args->no_vsd, "skip VSD (no depth images or renderings; AR_VSD is then 0)");
  cmd->add_option("--threads", args->threads, "worker threads (0: all cores)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024));
  cmd->callback([args, exit_code] { *exit_code = RunEval(*args); });
}

}  // namespace posevote::apps
