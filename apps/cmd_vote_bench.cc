// vote-bench: the voter swap experiment. The same inputs (synthetic frames, oracle fields at
// each noise level, the same vote subsets) go through each voter and then the same solver.
#include <filesystem>
#include <iostream>
#include <algorithm>
#include <map>
#include <numeric>
#include <optional>
#include <random>
#include <sstream>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "experiment.h"
#include "posevote/config/schema.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/synth/scene.h"
#include "posevote/util/files.h"
#include "posevote/util/strings.h"

namespace posevote::apps {

namespace {

struct VoteBenchArgs {
  std::string config;
  std::string voters = "wvwv,meanshift,ransac";
  std::vector<double> noise_deg;
  std::vector<double> outliers;
  std::vector<int> points;
  int frames = -1;             // -1: 5 synthetic frames, or every image of the dataset's split
  std::vector<int> objects;    // synthetic: one number (default 3); --dataset: the ids to score (default all)
  std::string dataset;         // a BOP dataset: its frames, ground truth and objects instead of synthetic ones
  std::string split = "test";
  int seed = 100;
  std::string out = "vote-bench-out";
  std::string json;
  std::vector<std::string> overrides;
};

std::string VoterKey(const std::string& name) { return util::StartsWith(name, "voter/") ? name : "voter/" + name; }

// The first `m` of a seeded permutation of the votes (all when m <= 0 or m >= M).
pipeline::VoteInput Subsample(const pipeline::VoteInput& in, int m, std::uint64_t seed) {
  const int total = in.num_points();
  if (m <= 0 || m >= total) return in;
  std::vector<int> idx(total);
  std::iota(idx.begin(), idx.end(), 0);
  std::mt19937_64 rng(seed);
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(m);
  return pipeline::GatherVotes(in.obj_id, in.offsets_have_magnitude, in.points, in.offsets, in.weights, idx);
}

struct Cell {
  std::string voter;
  double noise_deg = 0, outliers = 0;
  int points = 0;
  std::vector<ObjectScore> scores;
};

int RunVoteBench(const VoteBenchArgs& args) {
  auto base = LoadConfigOrReport(args.config, args.overrides);
  if (!base) return kExitUsage;
  PluginContext& ctx = Plugins();
  const bool sweeps_noise = !args.noise_deg.empty() || !args.outliers.empty();
  if (sweeps_noise && base->options.predictor.type != "predictor/oracle") {
    std::cerr << args.config << ": error: predictor.type: --noise-deg and --outliers set the noise of "
              << "predictor/oracle, but the config's predictor is " << base->options.predictor.type << "\n";
    return kExitUsage;
  }

  // One composed pipeline per voter; a voter other than the config's gets its defaults.
  std::vector<std::string> voter_keys;
  std::vector<std::unique_ptr<pipeline::Pipeline>> pipelines;
  for (const std::string& name : util::Split(args.voters, ',')) {
    if (name.empty()) continue;
    const std::string key = VoterKey(name);
    std::vector<std::string> overrides = args.overrides;
    if (key != base->options.voter.type) overrides.push_back("voter={type: " + key + "}");
    auto composed = ComposePipelineOrReport(args.config, overrides);
    if (composed == nullptr) return kExitUsage;
    voter_keys.push_back(key);
    pipelines.push_back(std::move(composed));
  }
  if (pipelines.empty()) {
    std::cerr << "error: --voters: no voter named\n";
    return kExitUsage;
  }

  const config::ConfigNode& predictor_params = base->options.predictor.params;
  auto param_or = [&](const char* name, double fallback) {
    const config::ConfigNode* n = predictor_params.Find(name);
    return (n != nullptr && n->AsFloat()) ? *n->AsFloat() : fallback;
  };
  const std::vector<double> noise_levels = args.noise_deg.empty() ? std::vector<double>{param_or("angular_noise_deg", 0)}
                                                                  : args.noise_deg;
  const std::vector<double> outlier_levels = args.outliers.empty() ? std::vector<double>{param_or("outlier_fraction", 0)}
                                                                   : args.outliers;
  const std::vector<int> point_counts = args.points.empty() ? std::vector<int>{0} : args.points;

  // The frames and objects: a dataset's split, or synthetic frames rendered here.
  std::optional<pipeline::SplitSource> source;
  util::Result<pipeline::ObjectSet> objects = pipeline::ObjectSet();
  int num_frames = args.frames > 0 ? args.frames : 5;
  std::vector<int> scored_ids;  // empty: every object
  if (!args.dataset.empty()) {
    pipeline::SplitSource::Options split;
    split.split = args.split;
    split.max_frames = std::max(args.frames, 0);
    util::Result<pipeline::SplitSource> opened = pipeline::SplitSource::Open(args.dataset, split);
    if (!opened.ok()) {
      std::cerr << "error: " << opened.status().ToString() << "\n";
      return kExitFailure;
    }
    source = std::move(opened).value();
    PrintModelWarnings(source->model_reports());
    objects = source->objects();
    num_frames = static_cast<int>(source->size());
    for (const int id : args.objects) {
      if (objects->count(id) == 0) {
        std::string known;
        for (const auto& [known_id, unused] : *objects) known += (known.empty() ? "" : ", ") + std::to_string(known_id);
        std::cerr << "error: --objects " << id << ": " << args.dataset << " has no such object (it has " << known
                  << ")\n";
        return kExitUsage;
      }
    }
    scored_ids = args.objects;
  } else {
    if (args.objects.size() > 1 || (!args.objects.empty() && (args.objects[0] < 1 || args.objects[0] > 8))) {
      std::cerr << "error: --objects: without --dataset, the number of synthetic objects (1 to 8)\n";
      return kExitUsage;
    }
    objects = synth::MakeSyntheticObjects(args.objects.empty() ? 3 : args.objects[0]);
    if (!objects.ok()) {
      std::cerr << "error: " << objects.status().ToString() << "\n";
      return kExitFailure;
    }
  }

  std::vector<Cell> cells;
  for (const std::string& key : voter_keys) {
    for (double noise : noise_levels) {
      for (double outlier : outlier_levels) {
        for (int points : point_counts) cells.push_back({key, noise, outlier, points, {}});
      }
    }
  }
  auto cell_index = [&](std::size_t v, std::size_t n, std::size_t o, std::size_t p) {
    return ((v * noise_levels.size() + n) * outlier_levels.size() + o) * point_counts.size() + p;
  };

  const pipeline::Pipeline& reference = *pipelines.front();
  for (int f = 0; f < num_frames; ++f) {
    const std::uint64_t frame_seed = static_cast<std::uint64_t>(args.seed) + static_cast<std::uint64_t>(f);
    auto frame = source ? source->LoadFrame(static_cast<std::size_t>(f))
                        : synth::RenderSyntheticFrame(objects.value(), {}, frame_seed);
    if (!frame.ok()) {
      std::cerr << "error: " << (source ? "frame " + std::to_string(f) : "synthetic frame " + std::to_string(frame_seed))
                << ": " << frame.status().ToString() << "\n";
      return kExitFailure;
    }
    auto observation = reference.Preprocess(frame.value());
    if (!observation.ok()) {
      std::cerr << "error: preprocessing frame " << frame_seed << ": " << observation.status().ToString() << "\n";
      return kExitFailure;
    }
    for (std::size_t n = 0; n < noise_levels.size(); ++n) {
      for (std::size_t o = 0; o < outlier_levels.size(); ++o) {
        config::ConfigNode params = predictor_params;
        if (sweeps_noise) {
          params.Set("angular_noise_deg", config::detail::ToNode(noise_levels[n]));
          params.Set("outlier_fraction", config::detail::ToNode(outlier_levels[o]));
        }
        auto predictor = ctx.registry.Create<pipeline::FieldPredictor>(base->options.predictor.type, params);
        if (!predictor.ok()) {
          std::cerr << "error: " << predictor.status().ToString() << "\n";
          return kExitFailure;
        }
        auto prediction = predictor.value()->Predict(frame.value(), observation.value(), objects.value());
        if (!prediction.ok()) {
          std::cerr << "error: predicting frame " << frame_seed << ": " << prediction.status().ToString() << "\n";
          return kExitFailure;
        }
        // The pipeline's vote inputs: one per object, or per instance with instances.max > 1.
        const std::vector<pipeline::ObjectVotes> inputs = reference.SplitVotes(
            prediction.value(), prediction.value().PointsOr(observation.value().points), objects.value());
        for (std::size_t p = 0; p < point_counts.size(); ++p) {
          std::map<int, std::uint64_t> instance;  // per object: the instances seen so far
          for (const pipeline::ObjectVotes& input : inputs) {
            const pipeline::VoteInput& full = input.votes;
            auto model = objects.value().find(full.obj_id);
            if (model == objects.value().end()) continue;
            if (!scored_ids.empty() && std::find(scored_ids.begin(), scored_ids.end(), full.obj_id) == scored_ids.end()) {
              continue;
            }
            const std::uint64_t subsample_seed = frame_seed * 1000 + full.obj_id + 7919 * instance[full.obj_id]++;
            const pipeline::VoteInput votes = Subsample(full, point_counts[p], subsample_seed);
            for (std::size_t v = 0; v < pipelines.size(); ++v) {
              const auto estimate = pipelines[v]->EstimatePose(votes, model->second, prediction.value().has_center);
              cells[cell_index(v, n, o, p)].scores.push_back(
                  ScoreEstimate(estimate, frame.value(), objects.value(), prediction.value().has_center));
            }
          }
        }
      }
    }
    std::cerr << "\rvote-bench: frame " << (f + 1) << "/" << num_frames << std::flush;
  }
  std::cerr << "\n";

  // Table, CSV, JSON.
  std::vector<std::vector<std::string>> rows;
  nlohmann::json json_rows = nlohmann::json::array();
  std::filesystem::create_directories(args.out);
  const std::string csv_path = args.out + "/vote_bench.csv";
  std::ostringstream csv;
  csv << "voter,noise_deg,outliers,points,trials,failures,kp_err_mean_mm,kp_err_median_mm,add_s_mean_mm,"
         "accuracy_adds_01d,add_s_auc,vote_ms_mean\n";
  for (const Cell& c : cells) {
    const ScoreSummary s = Summarise(c.scores);
    const std::string points = c.points > 0 ? std::to_string(c.points) : "all";
    rows.push_back({c.voter, Fixed(c.noise_deg, 1), Fixed(c.outliers, 2), points, std::to_string(s.trials),
                    Fixed(s.keypoint_error_mean_mm, 2), Fixed(s.keypoint_error_median_mm, 2), Fixed(s.add_s_mean_mm, 2),
                    Fixed(100 * s.accuracy, 1), Fixed(s.vote_ms_mean, 3)});
    csv << c.voter << "," << c.noise_deg << "," << c.outliers << "," << c.points << "," << s.trials << ","
        << s.failures << "," << s.keypoint_error_mean_mm << "," << s.keypoint_error_median_mm << "," << s.add_s_mean_mm
        << "," << s.accuracy << "," << s.add_s_auc << "," << s.vote_ms_mean << "\n";
    json_rows.push_back({{"voter", c.voter}, {"noise_deg", c.noise_deg}, {"outliers", c.outliers},
                         {"points", c.points}, {"trials", s.trials}, {"failures", s.failures},
                         {"kp_err_mean_mm", s.keypoint_error_mean_mm}, {"kp_err_median_mm", s.keypoint_error_median_mm},
                         {"add_s_mean_mm", s.add_s_mean_mm}, {"accuracy_adds_01d", s.accuracy},
                         {"add_s_auc", s.add_s_auc}, {"vote_ms_mean", s.vote_ms_mean}});
  }
  std::cout << FormatTable({"voter", "noise deg", "outliers", "points", "objects", "kp err mean mm", "kp err median mm",
                            "ADD-S mm", "ADD(-S)<0.1d %", "vote ms"},
                           rows);
  const std::string json_path = args.json.empty() ? args.out + "/vote_bench.json" : args.json;
  const std::string json_text =
      nlohmann::json{{"config", args.config},
                     {"frames", num_frames},
                     {"seed", args.seed},
                     {"dataset", args.dataset},
                     {"split", args.dataset.empty() ? "" : args.split},
                     {"rows", json_rows}}
          .dump(2) +
      "\n";
  for (const auto& [path, text] : {std::pair{csv_path, csv.str()}, std::pair{json_path, json_text}}) {
    if (util::Status st = util::WriteFileAtomically(path, text); !st.ok()) {
      std::cerr << "error: " << st.message() << "\n";
      return kExitFailure;
    }
  }

  // Chart: keypoint error against outlier fraction, one series per (voter, noise, points).
  std::vector<ChartSeries> series;
  for (std::size_t v = 0; v < voter_keys.size(); ++v) {
    for (std::size_t n = 0; n < noise_levels.size(); ++n) {
      for (std::size_t p = 0; p < point_counts.size(); ++p) {
        ChartSeries s;
        s.name = voter_keys[v].substr(6);
        if (noise_levels.size() > 1) s.name += " " + Fixed(noise_levels[n], 0) + "deg";
        if (point_counts.size() > 1) s.name += " M=" + std::to_string(point_counts[p]);
        for (std::size_t o = 0; o < outlier_levels.size(); ++o) {
          s.x.push_back(outlier_levels[o]);
          s.y.push_back(Summarise(cells[cell_index(v, n, o, p)].scores).keypoint_error_mean_mm);
        }
        series.push_back(std::move(s));
      }
    }
  }
  const std::string png_path = args.out + "/error_vs_outliers.png";
  if (util::Status st = WritePng(png_path, DrawLineChart(series, "keypoint error vs outlier fraction",
                                                         "outlier fraction", "mean keypoint error (mm)"));
      !st.ok()) {
    std::cerr << "error: " << st.message() << "\n";
    return kExitFailure;
  }
  std::cout << "\nwrote " << csv_path << ", " << json_path << ", " << png_path << "\n";
  return kExitOk;
}

}  // namespace

void AddVoteBenchCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<VoteBenchArgs>();
  CLI::App* cmd = app.add_subcommand("vote-bench", "voter swap experiment: the same inputs through each voter");
  cmd->add_option("--config", args->config, "pipeline config (its predictor makes the fields)")->required();
  cmd->add_option("--voters", args->voters, "comma-separated voters (wvwv,meanshift,ransac or voter/... keys)")
      ->capture_default_str();
  cmd->add_option("--noise-deg", args->noise_deg, "oracle angular noise levels (deg), comma-separated")->delimiter(',');
  cmd->add_option("--outliers", args->outliers, "oracle outlier fractions, comma-separated")->delimiter(',');
  cmd->add_option("--points", args->points, "votes per object (subsampled), comma-separated; default all")
      ->delimiter(',');
  cmd->add_option("--frames", args->frames, "synthetic frames (default 5), or at most this many of the dataset's images "
                                           "(default all)")
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--objects", args->objects,
                  "without --dataset: the number of synthetic objects (1-8, default 3); with --dataset: the object "
                  "ids to score, comma-separated (default all)")
      ->delimiter(',');
  cmd->add_option("--dataset", args->dataset,
                  "a BOP dataset: its images, ground truth and models (with their keypoint files) instead of "
                  "synthetic frames")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--split", args->split, "the dataset's split")->capture_default_str();
  cmd->add_option("--seed", args->seed, "seed of the first synthetic frame")->capture_default_str();
  cmd->add_option("--out", args->out, "output folder (CSV, JSON, PNG)")->capture_default_str();
  cmd->add_option("--json", args->json, "JSON output file (default OUT/vote_bench.json)");
  cmd->add_option("--set", args->overrides, "override a config value (repeatable)")->take_all();
  cmd->callback([args, exit_code] { *exit_code = RunVoteBench(*args); });
}

}  // namespace posevote::apps
