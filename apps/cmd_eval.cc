// eval: scores a BOP'19 results CSV against a BOP dataset split (eval/evaluation.h): a
// per-object table and totals on the terminal, a JSON file with every figure, and a PNG of the
// accuracy–threshold curve behind the YCB-Video AUC (docs/metrics.md).
//
// The estimates come from one of two sources, both scored by eval::EvaluateBopResults:
//   --results FILE.csv   a BOP'19 results CSV (any method's; bop_toolkit's format);
//   --config FILE        RunSplitEval (apps/experiment.h; `run --dataset` is the same command):
//                        the experiment runner takes the pipeline over the split (progress bar),
//                        --compare-voter re-votes the same fields, each voter's estimates go to a
//                        BOP'19 CSV (OUT/posevote-CONFIG[-VOTER]_DATASET-SPLIT.csv, the file name
//                        bop_toolkit's scripts parse; or --csv FILE for the first), are scored, and
//                        the per-stage time (preprocess, predict, mask_filter, vote, solve, refine)
//                        mean and p95 is reported. Refused frames are counted misses, reported
//                        grouped by reason; --fail-fast stops at the first; all refused: exit 1.
#include <algorithm>
#include <cctype>
#include <map>
#include <set>
#include <tuple>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "cli_util.h"
#include "commands.h"
#include "experiment.h"
#include "overlay.h"
#include "torch_commands.h"
#include "posevote/eval/evaluation.h"
#include "posevote/io/bop.h"
#include "posevote/io/bop_presets.h"
#include "posevote/io/results.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/pipeline/experiment.h"
#include "posevote/util/files.h"
#include "posevote/util/progress.h"
#include "posevote/util/strings.h"

namespace posevote::apps {

namespace {

// --results FILE.csv, or the split run of SplitEvalArgs (--config).
struct EvalArgs : SplitEvalArgs {
  std::string results;
};

// +∞ (a missed instance) as JSON null.
nlohmann::json Number(double value) { return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(); }

nlohmann::json AverageRecallJson(const eval::AverageRecall& ar) {
  return {{"thresholds", ar.thresholds}, {"recalls", ar.recalls}, {"mean", ar.mean}};
}

nlohmann::json ReportJson(const SplitEvalArgs& args, const std::string& results_file, const std::string& models_dir, const eval::EvaluationOptions& options,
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
                       {"proj_accuracy", o.proj_accuracy},
                       {"keypoint_error_mean_m", o.keypoint_error_mean_m},
                       {"keypoint_instances", o.keypoint_instances},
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
                         {"add_or_adds_correct", s.add_or_adds_correct},
                         {"proj_px", Number(s.proj_px)},
                         {"proj_correct", s.proj_correct},
                         {"keypoint_error_m", Number(s.keypoint_error_m)}});
  }
  return {{"dataset", args.dataset},
          {"preset", args.preset.empty() ? std::string("none") : args.preset},
          {"split", args.split},
          {"results", results_file},
          {"models_dir", models_dir},
          {"targets", report.targets_from_file ? args.targets : "every GT instance (no targets file)"},
          {"options",
           {{"symmetric_obj_ids", report.symmetric_obj_ids},
            {"vsd", report.vsd_computed},
            {"vsd_delta_m", options.vsd_options.delta_m},
            {"vsd_taus", options.vsd_options.taus},
            {"max_sym_disc_step", options.max_sym_disc_step},
            {"proj_threshold_px", options.proj_threshold_px},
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
            {"proj_accuracy", report.proj_accuracy},
            {"keypoint_error_mean_m", report.keypoint_error_mean_m},
            {"keypoint_instances", report.keypoint_instances},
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

eval::EvaluationOptions BaseOptions(const SplitEvalArgs& args) {
  eval::EvaluationOptions options;
  options.targets_file = args.targets;
  options.symmetric_obj_ids = args.symmetric;
  options.vsd = !args.no_vsd;
  options.num_threads = args.threads;
  return options;
}

// The per-object table and the totals of one report.
void PrintReport(const SplitEvalArgs& args, const std::string& models_dir, const eval::EvaluationReport& report,
                 const std::string& label) {
  std::cout << "eval" << (label.empty() ? "" : " (" + label + ")") << ": " << args.dataset << " split " << args.split
            << " (" << models_dir << "): " << report.images << " images, " << report.targets << " targets, "
            << report.instances << " instances"
            << (report.targets_from_file ? " from " + args.targets : " (no targets file: every GT instance)")
            << "\n      " << report.results_read << " estimates read, " << report.results_scored << " scored, "
            << report.results_unused << " not scored (beyond inst_count, or not a target)\n\n";
  const bool keypoints = report.keypoint_instances > 0;
  std::vector<std::vector<std::string>> rows;
  auto vsd_cell = [&](double ar) { return report.vsd_computed ? Fixed(100 * ar, 1) : std::string("-"); };
  auto kp_cell = [&](double m, int n) { return n > 0 ? Fixed(1e3 * m, 1) : std::string("-"); };
  for (const eval::ObjectEvaluation& o : report.objects) {
    std::vector<std::string> row = {std::to_string(o.obj_id), o.symmetric ? "yes" : "no", std::to_string(o.instances),
                                    Fixed(o.add_s_auc, 2), Fixed(o.add_or_adds_auc, 2), Fixed(100 * o.add_or_adds_accuracy, 2),
                                    Fixed(100 * o.proj_accuracy, 1)};
    if (keypoints) row.push_back(kp_cell(o.keypoint_error_mean_m, o.keypoint_instances));
    for (const std::string& c : {vsd_cell(o.ar_vsd), Fixed(100 * o.ar_mssd, 1), Fixed(100 * o.ar_mspd, 1), Fixed(100 * o.ar, 1)}) {
      row.push_back(c);
    }
    rows.push_back(row);
  }
  std::vector<std::string> all = {"all (pooled)", "", std::to_string(report.instances), Fixed(report.add_s_auc_all, 2),
                                  Fixed(report.add_or_adds_auc_all, 2), Fixed(100 * report.add_or_adds_accuracy, 2),
                                  Fixed(100 * report.proj_accuracy, 1)};
  if (keypoints) all.push_back(kp_cell(report.keypoint_error_mean_m, report.keypoint_instances));
  for (const std::string& c : {vsd_cell(report.bop.ar_vsd), Fixed(100 * report.bop.ar_mssd, 1),
                               Fixed(100 * report.bop.ar_mspd, 1), Fixed(100 * report.bop.ar, 1)}) {
    all.push_back(c);
  }
  rows.push_back(all);
  std::vector<std::string> header = {"obj", "sym", "inst", "ADD-S AUC", "ADD(-S) AUC", "ADD(-S)<0.1d %", "proj<5px %"};
  if (keypoints) header.push_back("kp err mm");
  for (const char* h : {"AR_VSD %", "AR_MSSD %", "AR_MSPD %", "AR %"}) header.push_back(h);
  std::cout << FormatTable(header, rows);
  std::cout << "average (per object): ADD-S AUC " << Fixed(report.add_s_auc_average, 2) << ", ADD(-S) AUC "
            << Fixed(report.add_or_adds_auc_average, 2) << "\n";
  std::cout << "BOP'19 (pooled): AR = " << Fixed(report.bop.ar, 4) << " = mean(AR_VSD "
            << (report.vsd_computed ? Fixed(report.bop.ar_vsd, 4) : std::string("not computed")) << ", AR_MSSD "
            << Fixed(report.bop.ar_mssd, 4) << ", AR_MSPD " << Fixed(report.bop.ar_mspd, 4) << ")\n\n";
}

// One scored voter (or one results file).
struct Scored {
  std::string label;  // the voter's key, or "" for a results file
  eval::EvaluationOptions options;
  eval::EvaluationReport report;
  double vote_ms = 0;
};

// Writes OUT/eval.json (the first report, with the others under "compare") and the accuracy–
// threshold PNG (ADD-S and ADD(-S) of the first, ADD-S of the others), both atomically.
int WriteReports(const SplitEvalArgs& args, const std::string& results_file, const std::string& models_dir,
                 const std::vector<Scored>& scored, const nlohmann::json& run_info) {
  std::error_code ec;
  std::filesystem::create_directories(args.out, ec);
  std::vector<ChartSeries> series;
  nlohmann::json j;
  for (std::size_t v = 0; v < scored.size(); ++v) {
    const Scored& sc = scored[v];
    std::vector<double> add_s, add_or_adds;
    for (const eval::InstanceScore& s : sc.report.instance_scores) {
      add_s.push_back(s.add_s_m);
      add_or_adds.push_back(s.add_or_adds_m);
    }
    const eval::AccuracyCurve add_s_curve = eval::ComputeAccuracyCurve(add_s, sc.options.auc_max_threshold_m);
    const eval::AccuracyCurve add_or_adds_curve = eval::ComputeAccuracyCurve(add_or_adds, sc.options.auc_max_threshold_m);
    nlohmann::json one = ReportJson(args, results_file, models_dir, sc.options, sc.report, add_s_curve, add_or_adds_curve);
    if (!sc.label.empty()) {
      one["voter"] = sc.label;
      one["vote_ms_mean"] = sc.vote_ms;
    }
    const std::string suffix = sc.label.empty() || scored.size() == 1 ? "" : " " + sc.label.substr(sc.label.find('/') + 1);
    for (int k = 0; k < (v == 0 ? 2 : 1); ++k) {
      ChartSeries c;
      c.name = (k == 0 ? "ADD-S" : "ADD(-S)") + suffix;
      const eval::AccuracyCurve& curve = k == 0 ? add_s_curve : add_or_adds_curve;
      for (std::size_t i = 0; i < curve.thresholds_m.size(); ++i) {
        c.x.push_back(100 * curve.thresholds_m[i]);  // cm
        c.y.push_back(100 * curve.accuracy[i]);
      }
      series.push_back(c);
    }
    if (v == 0) {
      j = one;
    } else {
      j["compare"].push_back(one);
    }
  }
  if (!run_info.is_null()) j["run"] = run_info;
  const std::string json_path = args.json.empty() ? args.out + "/eval.json" : args.json;
  if (util::Status s = util::WriteFileAtomically(json_path, j.dump(2) + "\n"); !s.ok()) {
    std::cerr << "error: " << s.message() << "\n";
    return kExitFailure;
  }
  const std::string png_path = args.out + "/accuracy_threshold.png";
  const std::string title = "accuracy vs threshold (AUC: ADD-S " + Fixed(scored[0].report.add_s_auc_all, 2) +
                            ", ADD(-S) " + Fixed(scored[0].report.add_or_adds_auc_all, 2) + ")";
  if (util::Status s = WritePng(png_path, DrawLineChart(series, title, "threshold (cm)", "accuracy (%)")); !s.ok()) {
    std::cerr << "error: " << s.message() << "\n";
    return kExitFailure;
  }
  std::cout << "wrote " << json_path << ", " << png_path << "\n";
  return kExitOk;
}

// What a preset expects of the test images, against the split's first image: a warning per
// difference (another dataset in a folder of a preset's name, or another sensor's split).
void CheckPresetImages(const SplitEvalArgs& args, const io::BopDataset& dataset) {
  if (args.expected_width <= 0 || dataset.scene_ids().empty()) return;
  const int scene = dataset.scene_ids().front();
  auto ids = dataset.ImageIds(scene);
  if (!ids.ok() || ids.value().empty()) return;
  auto info = dataset.ImageInfo(scene, ids.value().front());
  if (!info.ok()) return;  // reported where the frame is read
  const geometry::CameraIntrinsics& camera = info.value().camera;
  if (camera.width != args.expected_width || camera.height != args.expected_height) {
    std::cerr << "warning: preset " << args.preset << ": its test images are " << args.expected_width << "×"
              << args.expected_height << ", " << args.dataset << "/" << args.split << "'s are " << camera.width << "×"
              << camera.height << "\n";
  }
  if (std::abs(info.value().depth_scale - args.expected_depth_scale_mm) > 1e-9 * args.expected_depth_scale_mm) {
    std::cerr << "warning: preset " << args.preset << ": its depth images are in units of " << args.expected_depth_scale_mm
              << " mm, scene " << scene << "'s scene_camera.json says depth_scale " << info.value().depth_scale
              << " (the file's value is used)\n";
  }
}

std::string ScoringModelsDir(const SplitEvalArgs& args) {
  if (!args.models_dir.empty()) return args.models_dir;
  return std::filesystem::exists(std::filesystem::path(args.dataset) / "models_eval" / "models_info.json") ? "models_eval"
                                                                                                           : "models";
}

// The dataset the scores are computed on (its models from ScoringModelsDir, set in *models_dir),
// every model it lists read and checked once (io::ReadDatasetModel, via LoadCheckedModel: the
// scorer later gets the same models), the checks' warnings printed: all before the first frame.
// nullopt, the error printed, when the dataset cannot be opened or a model is unreadable or
// refused (exit 1, bad data).
std::optional<io::BopDataset> OpenScoringDatasetOrReport(const SplitEvalArgs& args, std::string* models_dir) {
  *models_dir = ScoringModelsDir(args);
  io::BopDatasetOptions options;
  options.split = args.split;
  options.camera_file = args.camera_file;
  options.models_dir = *models_dir;
  util::Result<io::BopDataset> dataset = io::BopDataset::Open(args.dataset, options);
  if (!dataset.ok()) {
    std::cerr << "error: " << dataset.status().message() << "\n";
    return std::nullopt;
  }
  std::vector<io::ModelReport> reports;
  for (const auto& [obj_id, info] : dataset->model_infos()) {
    util::Result<io::CheckedModel> model = dataset->LoadCheckedModel(obj_id);
    if (!model.ok()) {
      std::cerr << "error: " << model.status().message() << "\n";
      return std::nullopt;
    }
    reports.push_back(model->report);
  }
  PrintModelWarnings(reports);
  return std::move(dataset).value();
}

// The frames the run goes over: args.split of args.dataset (at most args.max_frames), the
// pipeline's models checked (their warnings printed unless they are the scoring models, whose
// warnings OpenScoringDatasetOrReport printed).
util::Result<pipeline::SplitSource> OpenRunSource(const SplitEvalArgs& args) {
  pipeline::SplitSource::Options source_options;
  source_options.split = args.split;
  source_options.camera_file = args.camera_file;
  source_options.models_dir = args.run_models_dir;
  source_options.num_keypoints = args.keypoints;
  source_options.max_frames = args.max_frames;
  util::Result<pipeline::SplitSource> source = pipeline::SplitSource::Open(args.dataset, source_options);
  if (source.ok() && args.run_models_dir != ScoringModelsDir(args)) PrintModelWarnings(source->model_reports());
  return source;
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

}  // namespace

namespace {

// The run of one shard (eval --shard) beside its first CSV.
std::string ShardSidecar(const std::string& csv) { return csv + ".shard.json"; }

// The second half of RunSplitEval, on a run of the split (one process's, or joined from shards):
// the CSVs, the scores, the overlays, OUT/eval.json; with `shard_info` (eval --shard) also the
// sidecar of the partial run.
int ReportSplitRun(const SplitEvalArgs& args, const pipeline::ExperimentReport& report,
                   const pipeline::SplitSource& source, const io::BopDataset& dataset, const std::string& models_dir,
                   const KeptFrames& overlays, const nlohmann::json& shard_info) {
  namespace fs = std::filesystem;
  std::cout << "eval: ran " << args.config << " over " << report.frames << " images of " << args.dataset << "/"
            << args.split << "; voters " << report.voters[0].voter;
  for (std::size_t v = 1; v < report.voters.size(); ++v) std::cout << ", " << report.voters[v].voter;
  std::cout << (report.voters.size() > 1 ? " (re-voting the same fields of one forward pass; the mask filter, when "
                                           "enabled, voted the centers with " + report.voters[0].voter + ")"
                                         : std::string())
            << "\n";
  if (report.refused_frames > 0) std::cout << RefusalSummary(report) << "\n";
  std::cout << "per-stage time (ms): " << StageLine(report.stage_times) << "\n\n";

  // The BOP'19 CSVs: the first voter's at --csv (or OUT/posevote-CONFIG_DATASET-SPLIT.csv), the
  // others beside it with the voter in the method name.
  const std::string method = "posevote-" + FileNameWord(fs::path(args.config).stem().string()) +
                             (shard_info.is_null() ? std::string()
                                                   : "-shard" + std::to_string(shard_info["shard"].get<int>()) + "of" +
                                                         std::to_string(shard_info["num_shards"].get<int>()));
  const std::string tail = "_" + FileNameWord(fs::path(args.dataset).filename().string()) + "-" + FileNameWord(args.split) + ".csv";
  nlohmann::json csvs = nlohmann::json::array();
  std::vector<Scored> scored;
  for (std::size_t v = 0; v < report.voters.size(); ++v) {
    const pipeline::VoterResults& voter = report.voters[v];
    const std::string csv = v == 0 && !args.csv.empty()
                                ? args.csv
                                : (fs::path(args.out) / (method + (v == 0 ? "" : "-" + FileNameWord(voter.voter.substr(voter.voter.find('/') + 1))) + tail)).string();
    std::error_code ec;
    if (fs::path(csv).has_parent_path()) fs::create_directories(fs::path(csv).parent_path(), ec);
    if (util::Status s = io::WriteBopResults(csv, voter.results); !s.ok()) {
      std::cerr << "error: " << s.message() << "\n";
      return kExitFailure;
    }
    csvs.push_back({{"voter", voter.voter}, {"csv", csv}, {"estimates", voter.results.size()},
                    {"failed_objects", voter.failed_objects}});
    Scored sc;
    sc.label = voter.voter;
    sc.options = ScoringOptions(report, v, source.objects(), BaseOptions(args));
    auto evaluated = eval::EvaluateBopResults(dataset, voter.results, sc.options);
    if (!evaluated.ok()) {
      std::cerr << "error: " << evaluated.status().message() << "\n";
      return kExitFailure;
    }
    sc.report = std::move(evaluated).value();
    sc.vote_ms = MeanVoteMs(voter);
    PrintReport(args, models_dir, sc.report, report.voters.size() > 1 ? voter.voter : "");
    scored.push_back(std::move(sc));
  }
  if (!shard_info.is_null()) {
    // The partial run beside its first CSV, for eval --merge.
    nlohmann::json sidecar = shard_info;
    sidecar["run"] = RunToJson(report);
    const std::string path = ShardSidecar(csvs[0]["csv"]);
    if (util::Status s = util::WriteFileAtomically(path, sidecar.dump() + "\n"); !s.ok()) {
      std::cerr << "error: " << s.message() << "\n";
      return kExitFailure;
    }
    std::cout << "shard " << shard_info["shard"] << "/" << shard_info["num_shards"] << ": wrote " << path
              << " (join the shards with: posevote eval --merge CSV... --dataset " << args.dataset << ")\n";
  }
  if (scored.size() > 1) {
    std::vector<std::vector<std::string>> rows;
    for (const Scored& sc : scored) {
      rows.push_back({sc.label, Fixed(sc.report.add_s_auc_all, 2), Fixed(sc.report.add_or_adds_auc_all, 2),
                      Fixed(100 * sc.report.add_or_adds_accuracy, 2),
                      sc.report.keypoint_instances > 0 ? Fixed(1e3 * sc.report.keypoint_error_mean_m, 1) : "-",
                      Fixed(100 * sc.report.bop.ar, 1), Fixed(sc.vote_ms, 3)});
    }
    std::cout << "voters on the same fields:\n"
              << FormatTable({"voter", "ADD-S AUC", "ADD(-S) AUC", "ADD(-S)<0.1d %", "kp err mm", "AR %", "vote ms"}, rows)
              << "\n";
  }
  for (const KeptFrames::Kept& kept : overlays.kept()) {
    for (std::size_t v = 0; v < report.voters.size(); ++v) {
      std::string name = kept.outcome.frame_id;
      std::replace(name.begin(), name.end(), '/', '_');
      const std::string label = report.voters[v].voter.substr(report.voters[v].voter.find('/') + 1);
      const std::string path = (fs::path(args.out) / (name + "_" + label + ".png")).string();
      if (util::Status s = WritePng(path, DrawOverlay(kept.frame, kept.outcome.poses[v],
                                                      OverlayMarks(kept, v, report.voters[v], scored[v].report),
                                                      source.objects(), "posevote: " + kept.outcome.frame_id + " " + label));
          !s.ok()) {
        std::cerr << "error: " << s.message() << "\n";
        return kExitFailure;
      }
    }
  }
  nlohmann::json stages = nlohmann::json::object();
  for (const pipeline::StageTimes::Stat& st : report.stage_times.Stats()) {
    stages[st.stage] = {{"mean", st.mean_ms}, {"p95", st.p95_ms}, {"frames", st.frames}};
  }
  nlohmann::json refusals = nlohmann::json::array();
  for (const auto& [reason, count] : report.refusals) refusals.push_back({{"reason", reason}, {"frames", count}});
  const nlohmann::json run_info = {{"config", args.config},        {"overrides", args.overrides},
                                   {"frames", report.frames},      {"refused_frames", report.refused_frames},
                                   {"refusals", refusals},         {"csv", csvs},
                                   {"stage_ms", stages}};
  if (int rc = WriteReports(args, csvs[0]["csv"], models_dir, scored, run_info); rc != kExitOk) return rc;
  if (report.refused_frames == report.frames) {
    std::cerr << "error: " << args.config << ": the pipeline refused every frame of " << args.dataset << "/" << args.split
              << ": " << RefusalSummary(report) << "\n";
    return kExitFailure;
  }
  if (const pipeline::VoterResults& first = report.voters[0]; first.results.empty() && first.failed_objects > 0) {
    // Frames ran, but no object got a pose: as much a failure as refusing every frame.
    std::string reasons;
    for (std::size_t i = 0; i < first.failures.size() && i < 3; ++i) {
      reasons += (i == 0 ? "" : "; ") + std::to_string(first.failures[i].second) + " × " + first.failures[i].first;
    }
    std::cerr << "error: " << args.config << ": every one of the " << first.failed_objects << " object estimate(s) of "
              << args.dataset << "/" << args.split << " failed: " << reasons << "\n";
    return kExitFailure;
  }
  return kExitOk;
}


// eval --merge: the sidecars of every shard's first CSV, joined in shard order and reported as
// the one run they make.
int RunMergedEval(const SplitEvalArgs& args) {
  struct Part {
    nlohmann::json info;
    pipeline::ExperimentReport run;
  };
  std::map<int, Part> parts;
  int num_shards = -1;
  for (const std::string& csv : args.merge) {
    const std::string path = ShardSidecar(csv);
    std::ifstream is(path);
    if (!is) {
      std::cerr << "error: " << path << ": cannot open (eval --merge takes the first CSV of each `eval --shard` run; "
                << "its run is in CSV.shard.json beside it)\n";
      return kExitFailure;
    }
    Part part;
    int shard = -1;
    try {
      is >> part.info;
      shard = part.info.at("shard").get<int>();
      const int of = part.info.at("num_shards").get<int>();
      if (num_shards < 0) num_shards = of;
      if (of != num_shards) {
        std::cerr << "error: " << path << ": num_shards: " << of << ", but " << args.merge.front() << " is of "
                  << num_shards << "\n";
        return kExitFailure;
      }
      if (parts.count(shard) > 0) {
        std::cerr << "error: " << path << ": shard " << shard << " is given twice\n";
        return kExitFailure;
      }
      auto run = RunFromJson(part.info.at("run"));
      if (!run.ok()) {
        std::cerr << "error: " << path << ": " << run.status().message() << "\n";
        return kExitFailure;
      }
      part.run = std::move(run).value();
      part.info.erase("run");
      parts.emplace(shard, std::move(part));
    } catch (const std::exception& e) {
      std::cerr << "error: " << path << ": " << e.what() << "\n";
      return kExitFailure;
    }
    auto rows = io::ReadBopResults(csv);
    if (!rows.ok()) {
      std::cerr << "error: " << rows.status().message() << "\n";
      return kExitFailure;
    }
    const pipeline::ExperimentReport& run = parts.at(shard).run;
    if (run.voters.empty() || rows.value().size() != run.voters[0].results.size()) {
      std::cerr << "error: " << csv << ": " << rows.value().size() << " estimates, but " << path << " has "
                << (run.voters.empty() ? 0 : run.voters[0].results.size()) << " (the files are not of one run)\n";
      return kExitFailure;
    }
  }
  for (int i = 0; i < num_shards; ++i) {
    if (parts.count(i) == 0) {
      std::cerr << "error: eval --merge: shard " << i << " of " << num_shards << " is missing\n";
      return kExitFailure;
    }
  }
  const nlohmann::json& first = parts.at(0).info;
  for (const auto& [i, part] : parts) {
    for (const char* key : {"config", "split", "frames_total", "keypoints", "max_frames"}) {
      if (part.info.at(key) != first.at(key)) {
        std::cerr << "error: eval --merge: shard " << i << " has " << key << " " << part.info.at(key).dump()
                  << ", shard 0 has " << first.at(key).dump() << " (not shards of one run)\n";
        return kExitFailure;
      }
    }
  }
  SplitEvalArgs merged_args = args;
  merged_args.config = first.at("config").get<std::string>();
  merged_args.overrides = first.at("overrides").get<std::vector<std::string>>();
  merged_args.split = first.at("split").get<std::string>();
  merged_args.keypoints = first.at("keypoints").get<int>();
  merged_args.max_frames = first.at("max_frames").get<int>();
  std::string models_dir;
  const std::optional<io::BopDataset> dataset = OpenScoringDatasetOrReport(merged_args, &models_dir);
  if (!dataset) return kExitFailure;
  auto source = OpenRunSource(merged_args);
  if (!source.ok()) {
    std::cerr << "error: " << source.status().message() << "\n";
    return kExitFailure;
  }
  if (source.value().size() != first.at("frames_total").get<std::size_t>()) {
    std::cerr << "error: eval --merge: " << args.dataset << "/" << merged_args.split << " has " << source.value().size()
              << " frames, the shards were run over " << first.at("frames_total") << "\n";
    return kExitFailure;
  }
  std::vector<pipeline::ExperimentReport> runs;
  for (auto& [i, part] : parts) runs.push_back(std::move(part.run));
  std::cout << "eval --merge: " << num_shards << " shards of " << merged_args.config << "\n";
  return ReportSplitRun(merged_args, MergeRuns(runs), source.value(), dataset.value(), models_dir, KeptFrames(0),
                        nullptr);
}

}  // namespace

int RunSplitEval(const SplitEvalArgs& args) {
  if (!args.merge.empty()) return RunMergedEval(args);
  auto composed = ComposeExperiment(FileConfigLoader(args.config, args.overrides), args.compare_voters);
  if (!composed) return kExitUsage;
  std::string models_dir;
  const std::optional<io::BopDataset> dataset = OpenScoringDatasetOrReport(args, &models_dir);
  if (!dataset) return kExitFailure;
  CheckPresetImages(args, dataset.value());
  auto source = OpenRunSource(args);
  if (!source.ok()) {
    std::cerr << "error: " << source.status().message() << "\n";
    return kExitFailure;
  }
  // Which frames this process runs: all, shard I/N (--shard), or its rank's shard in a process group.
  int shard = 0, num_shards = 1;
  if (!args.shard.empty()) {
    auto parsed = ParseShard(args.shard);
    if (!parsed.ok()) {
      std::cerr << "error: " << parsed.status().message() << "\n";
      return kExitUsage;
    }
    std::tie(shard, num_shards) = parsed.value();
  }
#ifdef POSEVOTE_WITH_TORCH
  // The process group (libposevote_cli_torch.so, torch_commands.h) only when one may be asked for.
  std::unique_ptr<RankGroup> group;
  const TorchCommands* torch = nullptr;
  if (MayJoinProcessGroup(args.dist)) {
    torch = TorchCommandsOrReport("eval");
    if (torch == nullptr) return kExitUsage;
  }
  util::Result<std::optional<nn::DistributedOptions>> dist = std::optional<nn::DistributedOptions>();  // alone
  if (torch != nullptr) dist = torch->resolve_distributed(args.dist);
  if (!dist.ok()) {
    std::cerr << "error: " << dist.status().message() << "\n";
    return kExitUsage;
  }
  if (dist.value()) {
    if (!args.shard.empty()) {
      std::cerr << "error: eval: --shard runs one shard alone; in a process group each rank runs its own\n";
      return kExitUsage;
    }
    auto joined = torch->join_group(*dist.value());
    if (!joined.ok()) {
      std::cerr << "error: " << joined.status().message() << "\n";
      return kExitFailure;
    }
    group = std::move(joined).value();
    shard = group->rank(), num_shards = group->world_size();
  }
  const bool root = group == nullptr || group->is_root();
#else
  const bool root = true;
#endif
  const auto [first_frame, end_frame] = SceneShard(source.value(), shard, num_shards);
  const pipeline::SplitSource part = source.value().Slice(first_frame, end_frame);
  if (!args.shard.empty() && part.size() == 0) {
    std::cerr << "error: --shard " << args.shard << ": shard " << shard << " is empty: " << args.dataset << "/"
              << args.split << " has fewer scenes than " << num_shards << " shards\n";
    return kExitUsage;
  }
  if (num_shards > 1) {
    std::cerr << "eval: shard " << shard << "/" << num_shards << ": frames [" << first_frame << ", " << end_frame
              << ") of " << source.value().size() << "\n";
  }
  if (const std::string warning = pipeline::UnknownObjectsWarning(composed->pipeline->options(), part.objects());
      root && !warning.empty()) {
    std::cerr << "warning: " << warning << "\n";
  }
  if (const io::BopDataset* split = part.dataset(); root && split != nullptr && part.size() > 0) {
    const auto [scene, im] = part.image(0);
    if (auto info = split->ImageInfo(scene, im); info.ok()) {
      const std::string warning = pipeline::ImageSizeWarning(composed->pipeline->options(), info.value().camera.width,
                                                             info.value().camera.height);
      if (!warning.empty()) std::cerr << "warning: " << warning << "\n";
    }
  }
  KeptFrames overlays(args.overlays);
  std::vector<pipeline::ExperimentSink*> sinks = {&overlays};
  pipeline::ExperimentOptions run_options;
  run_options.fail_fast = args.fail_fast;
  util::ProgressBar bar(static_cast<std::int64_t>(part.size()), "eval " + args.split, std::cerr);
  auto run = pipeline::RunExperiment(*composed->pipeline, composed->compare, part, run_options, sinks,
                                     root ? &bar : nullptr);
  if (root) bar.Finish();
  if (!run.ok()) {
    std::cerr << "error: " << run.status().message() << "\n";
    return kExitFailure;
  }
#ifdef POSEVOTE_WITH_TORCH
  if (group != nullptr) {
    // Every rank's run to rank 0, which reports the split as one process would.
    auto gathered = group->GatherToRoot(RunToJson(run.value()).dump(), "eval: gathering the runs of the shards");
    if (!gathered.ok()) {
      std::cerr << "error: " << gathered.status().message() << "\n";
      return kExitFailure;
    }
    if (!root) return kExitOk;
    std::vector<pipeline::ExperimentReport> runs;
    for (std::size_t r = 0; r < gathered.value().size(); ++r) {
      auto one = RunFromJson(nlohmann::json::parse(gathered.value()[r]));
      if (!one.ok()) {
        std::cerr << "error: the run of rank " << r << ": " << one.status().message() << "\n";
        return kExitFailure;
      }
      runs.push_back(std::move(one).value());
    }
    return ReportSplitRun(args, MergeRuns(runs), source.value(), dataset.value(), models_dir, overlays, nullptr);
  }
#endif
  nlohmann::json shard_info;
  if (!args.shard.empty()) {
    shard_info = {{"shard", shard},           {"num_shards", num_shards},   {"config", args.config},
                  {"overrides", args.overrides}, {"split", args.split},     {"keypoints", args.keypoints},
                  {"max_frames", args.max_frames}, {"frames_total", source.value().size()},
                  {"frames", {first_frame, end_frame}}};
  }
  return ReportSplitRun(args, run.value(), part, dataset.value(), models_dir, overlays, shard_info);
}

bool ApplyDatasetPreset(SplitEvalArgs& args) {
  const io::BopDatasetPreset* preset = nullptr;
  std::string how = "--preset";
  if (args.preset.empty()) {
    preset = io::DetectBopDatasetPreset(args.dataset);
    how = "from the folder name; --preset none turns it off";
  } else if (args.preset != "none") {
    preset = io::FindBopDatasetPreset(args.preset);
    if (preset == nullptr) {
      std::string names;
      for (const io::BopDatasetPreset& p : io::BopDatasetPresets()) names += (names.empty() ? "" : ", ") + p.name;
      std::cerr << "error: --preset " << args.preset << ": no such preset (there are " << names << ", and none)\n";
      return false;
    }
  }
  if (preset == nullptr) return true;
  args.preset = preset->name;
  std::vector<std::string> set;
  if (!args.split_given) {
    args.split = preset->split;
    set.push_back("split " + args.split);
  }
  if (args.camera_file.empty() && !preset->camera_file.empty() &&
      std::filesystem::exists(std::filesystem::path(args.dataset) / preset->camera_file)) {
    args.camera_file = preset->camera_file;
    set.push_back("camera " + args.camera_file);
  }
  if (!args.targets_given) {
    args.targets = preset->targets_file;
    set.push_back("targets " + args.targets);
  }
  if (!args.symmetric_given) {
    args.symmetric = preset->symmetric_obj_ids;
    std::string ids;
    for (const int id : args.symmetric) ids += (ids.empty() ? "" : ",") + std::to_string(id);
    set.push_back("ADD-S objects " + ids);
  }
  if (!args.models_dir_given) {
    if (std::filesystem::exists(std::filesystem::path(args.dataset) / preset->scoring_models_dir / "models_info.json")) {
      args.models_dir = preset->scoring_models_dir;
      set.push_back("scored on " + args.models_dir);
    } else {
      std::cerr << "warning: preset " << preset->name << ": " << args.dataset << " has no " << preset->scoring_models_dir
                << "/ (BOP's evaluation models, which the papers score on): scoring on models/\n";
    }
  }
  if (std::filesystem::exists(std::filesystem::path(args.dataset) / preset->models_dir / "models_info.json")) {
    args.run_models_dir = preset->models_dir;
    if (args.run_models_dir != "models") set.push_back("pipeline models " + args.run_models_dir);
  }
  args.expected_width = preset->width;
  args.expected_height = preset->height;
  args.expected_depth_scale_mm = preset->depth_scale_mm;
  std::ostringstream depth;
  depth << preset->depth_scale_mm;
  set.push_back(std::to_string(preset->width) + "×" + std::to_string(preset->height) + " images, depth in " +
                depth.str() + " mm units (checked)");
  std::cerr << "eval: preset " << preset->name << " (" << preset->description << "; " << how << "): "
            << util::Join(set, ", ") << "\n";
  return true;
}

namespace {

int RunEval(const EvalArgs& args) {
  if (!args.merge.empty()) {
    if (!args.results.empty() || !args.config.empty() || !args.shard.empty()) {
      std::cerr << "error: eval: --merge joins the shards of a --config run; it takes no --results, --config or --shard\n";
      return kExitUsage;
    }
    return RunSplitEval(args);
  }
  if (!args.shard.empty() && args.config.empty()) {
    std::cerr << "error: eval: --shard belongs to --config\n";
    return kExitUsage;
  }
  if (args.results.empty() == args.config.empty()) {
    std::cerr << "error: eval: give either --results FILE.csv (score a results file) or --config FILE (run a "
                 "pipeline over the split and score it)\n";
    return kExitUsage;
  }
  if (args.config.empty() && (!args.overrides.empty() || !args.csv.empty() || args.max_frames != 0 ||
                              !args.compare_voters.empty() || args.fail_fast || args.overlays != 0)) {
    std::cerr << "error: eval: --set, --csv, --max-frames, --compare-voter, --fail-fast and --overlays belong to --config\n";
    return kExitUsage;
  }
  if (!args.config.empty()) return RunSplitEval(args);
  std::string models_dir;
  const std::optional<io::BopDataset> dataset = OpenScoringDatasetOrReport(args, &models_dir);
  if (!dataset) return kExitFailure;
  CheckPresetImages(args, dataset.value());
  auto results = io::ReadBopResults(args.results);
  if (!results.ok()) {
    std::cerr << "error: " << results.status().message() << "\n";
    // A --results path that does not exist is a usage error, like every missing path of the
    // command line (CLI11's ExistingFile checks); a file that is there but bad is bad data.
    return results.status().code() == util::StatusCode::kNotFound ? kExitUsage : kExitFailure;
  }
  Scored sc;
  sc.options = BaseOptions(args);
  auto evaluated = eval::EvaluateBopResults(dataset.value(), results.value(), sc.options);
  if (!evaluated.ok()) {
    std::cerr << "error: " << evaluated.status().message() << "\n";
    return kExitFailure;
  }
  sc.report = std::move(evaluated).value();
  PrintReport(args, models_dir, sc.report, "");
  return WriteReports(args, args.results, models_dir, {sc}, nullptr);
}

constexpr const char* kPresetHelp =
    "dataset preset: ycbv, lm, lmo, tless, mp6d (split, camera, targets, ADD-S objects, models_eval, image size "
    "and depth scale as the papers use them; docs/datasets.md) or none; default: the preset named like the "
    "--dataset folder. --split, --targets, --symmetric and --models-dir override it";

void AddPresetOption(CLI::App* cmd, SplitEvalArgs* args) {
  cmd->add_option("--preset", args->preset, kPresetHelp);
}

// Which of the values a preset sets the command line gave.
void NotePresetOverrides(const CLI::App& cmd, SplitEvalArgs& args) {
  args.split_given = cmd.count("--split") > 0;
  args.targets_given = cmd.count("--targets") > 0;
  args.symmetric_given = cmd.count("--symmetric") > 0;
  args.models_dir_given = cmd.count("--models-dir") > 0;
}

}  // namespace

void AddEvalCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* cmd =
      app.add_subcommand("eval", "score a pipeline (--config) or BOP'19 results (--results) on a BOP dataset split (ADD(-S) AUC, VSD/MSSD/MSPD AR)");
  cmd->add_option("--dataset", args->dataset, "BOP dataset root")->required()->check(CLI::ExistingDirectory);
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
  cmd->add_option("--compare-voter", args->compare_voters,
                  "with --config: also vote the same fields with this voter (repeatable; no second network)");
  cmd->add_flag("--fail-fast", args->fail_fast, "with --config: stop at the first frame the pipeline refuses");
  cmd->add_option("--shard", args->shard,
                  "with --config: run only shard I of N (I/N; whole scenes, balanced by frames) and write its partial "
                  "CSVs and CSV.shard.json (docs/scale-out.md)");
  cmd->add_option("--merge", args->merge,
                  "join the first CSVs of every `--shard` run (their CSV.shard.json beside them) and score them as one run")
      ->expected(1, -1);
#ifdef POSEVOTE_WITH_TORCH
  AddDistributedOptions(cmd, &args->dist);  // with --config: each rank runs its shard, rank 0 reports
#endif
  cmd->add_option("--overlays", args->overlays, "with --config: overlay PNGs of the first N frames per voter")
      ->check(CLI::NonNegativeNumber);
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
  AddPresetOption(cmd, args.get());
  cmd->callback([args, cmd, exit_code] {
    NotePresetOverrides(*cmd, *args);
    *exit_code = ApplyDatasetPreset(*args) ? RunEval(*args) : kExitUsage;
  });
}

}  // namespace posevote::apps
