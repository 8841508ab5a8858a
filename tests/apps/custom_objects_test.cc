// The custom-object path of the command line (docs/datasets.md), end to end with the real
// binary: PLY files another program wrote (tests/io/make_model_plys.py) → `model check` →
// `synth --models --objects` / `dataset add-object` → `eval --config configs/oracle.yaml` and
// `vote-bench --dataset`.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli_run.h"

namespace {

namespace fs = std::filesystem;
using posevote::testing::CliRun;
using posevote::testing::Contains;
using posevote::testing::Posevote;

std::string Config(const std::string& name) { return std::string(POSEVOTE_SOURCE_DIR) + "/configs/" + name; }

nlohmann::json Json(const fs::path& path) {
  std::ifstream is(path);
  return nlohmann::json::parse(is);
}

// A fresh folder with the script's PLY files.
fs::path Models(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("posevote_custom_" + name);
  fs::remove_all(dir);
  const std::string command =
      "/usr/bin/python3 " + std::string(POSEVOTE_SOURCE_DIR) + "/tests/io/make_model_plys.py " + dir.string();
  EXPECT_EQ(std::system(command.c_str()), 0) << command;
  return dir;
}

TEST(CustomObjects, ModelCheckExitCodes) {
  const fs::path dir = Models("check");
  CliRun r = Posevote("model check " + (dir / "box_m.ply").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "the extent suggests metres (diameter 0.1972 m): pass --scale 1")) << r.output;
  r = Posevote("model check " + (dir / "box_m.ply").string() + " --scale 1");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "diameter  0.1972 m")) << r.output;
  r = Posevote("model check " + (dir / "scan_mm_off.ply").string());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "warning: the origin is 0.6103 m from the bounding-box centre")) << r.output;
  EXPECT_TRUE(Contains(r.output, "dropped 2 degenerate face(s)")) << r.output;
  r = Posevote("model check " + (dir / "scan_mm_off.ply").string() + " --center");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "moved the origin there (--center)")) << r.output;
  EXPECT_EQ(Posevote("model check " + (dir / "missing.ply").string()).exit_code, 2);
  EXPECT_EQ(Posevote("model check " + (dir / "box_m.ply").string() + " --scale -1").exit_code, 2);
  EXPECT_EQ(Posevote("model").exit_code, 2);
  // Not a PLY: the work failed.
  std::ofstream(dir / "bad.ply") << "ply\nformat nope\n";
  r = Posevote("model check " + (dir / "bad.ply").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, (dir / "bad.ply").string())) << r.output;
  // keypoints runs the same check.
  r = Posevote("keypoints " + (dir / "box_m.ply").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "pass --scale 1")) << r.output;
  r = Posevote("keypoints " + (dir / "box_m.ply").string() + " --scale 1 --obj-id 3");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(Json(dir / "box_m_keypoints.json")["obj_id"].get<int>(), 3);
  fs::remove_all(dir);
}

TEST(CustomObjects, SynthRefusesWhatItUsedToClampOrSkip) {
  const fs::path dir = Models("synth_refusals");
  const fs::path out = fs::temp_directory_path() / "posevote_custom_synth_refusals_out";
  const std::string base = "synth --out " + out.string() + " --scenes 1 --frames 1 --width 64 --height 48";
  fs::remove_all(out);
  // A model in metres read as millimetres.
  fs::create_directories(dir / "metres");
  fs::copy_file(dir / "box_m.ply", dir / "metres" / "box_m.ply");
  CliRun r = Posevote(base + " --models " + (dir / "metres").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, (dir / "metres" / "box_m.ply").string() + ": diameter 0.1972 mm")) << r.output;
  fs::remove_all(out);
  // An empty --models folder.
  fs::create_directories(dir / "empty");
  r = Posevote(base + " --models " + (dir / "empty").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "has no *.ply file (it is empty)")) << r.output;
  fs::remove_all(out);
  // More objects per scene than there are; an unknown id; no objects at all.
  r = Posevote(base + " --objects 1,2 --min-objects 3");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "--min-objects 3 is more than the 2 object(s)")) << r.output;
  fs::remove_all(out);
  r = Posevote(base + " --objects 1,99");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "--objects 99: no such object (there are 1 l_block, 2 can")) << r.output;
  fs::remove_all(out);
  r = Posevote(base + " --no-builtin");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  fs::remove_all(out);
  // A file named after a built-in's id.
  fs::create_directories(dir / "clash");
  fs::copy_file(dir / "scan_mm_off.ply", dir / "clash" / "obj_000002.ply");
  r = Posevote(base + " --models " + (dir / "clash").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "object id 2 (from the file name) is also the built-in 'can'")) << r.output;
  fs::remove_all(out);
  fs::remove_all(dir);
}

// synth with the user's models only, every object in every scene, then a third object added,
// then the oracle pipeline scored on it and vote-bench on the dataset.
TEST(CustomObjects, FromPlyFilesToAScoredDataset) {
  const fs::path dir = Models("end_to_end");
  const fs::path models = dir / "models";
  fs::create_directories(models);
  fs::copy_file(dir / "scan_mm_off.ply", models / "scan_mm_off.ply");
  fs::copy_file(dir / "scan_mm_off.ply", models / "obj_000012.ply");
  std::ofstream(models / "notes.txt") << "not a model\n";
  const fs::path data = dir / "data";
  CliRun r = Posevote("synth --out " + data.string() + " --models " + models.string() +
                      " --center --no-builtin --objects 7,12 --scenes 2 --frames 2 --width 160 --height 120 --seed 5");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "warning: " + (models / "scan_mm_off.ply").string() + ": the origin is 0.6103 m"))
      << r.output;
  EXPECT_TRUE(Contains(r.output, "notes.txt: not a .ply file and no model's texture: skipped")) << r.output;
  // Every requested object in every frame.
  for (const char* scene : {"000000", "000001"}) {
    const nlohmann::json gt = Json(data / "test" / scene / "scene_gt.json");
    ASSERT_EQ(gt.size(), 2u);
    for (const auto& [im, instances] : gt.items()) {
      std::set<int> ids;
      for (const auto& g : instances) ids.insert(g["obj_id"].get<int>());
      EXPECT_EQ(ids, (std::set<int>{7, 12})) << scene << "/" << im;
    }
  }
  // The id ↔ file mapping, models/ and models_eval/.
  const nlohmann::json objects = Json(data / "posevote_objects.json");
  ASSERT_EQ(objects["objects"].size(), 2u);
  EXPECT_EQ(objects["objects"][0]["obj_id"], 7);
  EXPECT_EQ(objects["objects"][0]["name"], "scan_mm_off");
  EXPECT_EQ(objects["objects"][0]["source"], fs::absolute(models / "scan_mm_off.ply").lexically_normal().string());
  EXPECT_EQ(objects["objects"][0]["centred"], true);
  EXPECT_EQ(objects["objects"][1]["obj_id"], 12);
  EXPECT_EQ(Json(data / "models" / "models_info.json")["7"]["posevote_source"], objects["objects"][0]["source"]);
  for (const char* folder : {"models", "models_eval"}) {
    const nlohmann::json info = Json(data / folder / "models_info.json");
    EXPECT_EQ(info.size(), 2u) << folder;
    EXPECT_NEAR(info["7"]["min_x"].get<double>(), -40.0, 1e-3) << folder;  // centred
    EXPECT_TRUE(fs::exists(data / folder / "obj_000012.ply")) << folder;
  }

#ifdef POSEVOTE_WITH_TORCH
  // A learned pipeline says before the first frame that its network knows none of these objects
  // (and then finds none: exit 0, nothing refused)...
  r = Posevote("eval --config " + Config("dftr-tiny.yaml") + " --dataset " + data.string() +
               " --split test --no-vsd --out " + (dir / "learned").string());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  const std::size_t unknown = r.output.find(
      "warning: the network (predictor/learned, num_classes 7) knows objects 1-6; none of the dataset's objects "
      "(7, 12) is among them");
  EXPECT_NE(unknown, std::string::npos) << r.output;
  EXPECT_LT(unknown, r.output.find("eval: ran")) << r.output;
#endif

  // --max-objects says otherwise: one object per scene.
  r = Posevote("synth --out " + (dir / "one").string() + " --models " + models.string() +
               " --no-builtin --objects 7,12 --max-objects 1 --scenes 1 --frames 1 --width 64 --height 48");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(Json(dir / "one" / "test" / "000000" / "scene_gt.json")["0"].size(), 1u);
#ifdef POSEVOTE_WITH_TORCH
  // ... and that it is built for another image size, before refusing every frame (exit 1).
  r = Posevote("eval --config " + Config("dftr-tiny.yaml") + " --dataset " + (dir / "one").string() +
               " --split test --no-vsd --out " + (dir / "learned_64").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  const std::size_t size = r.output.find("warning: the network (predictor/learned) is built for 160×120 images, "
                                         "the dataset's are 64×48: it will refuse every frame");
  EXPECT_NE(size, std::string::npos) << r.output;
  EXPECT_LT(size, r.output.find("the pipeline refused every frame")) << r.output;
#endif

  // A third object: the next id, symmetries, a taken id refused, --replace.
  r = Posevote("dataset add-object --symmetry discrete:x180 " + data.string() + " --symmetry discrete:y180 " +
               (dir / "box_m.ply").string() + " --scale 1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "added object 13")) << r.output;
  EXPECT_TRUE(Contains(r.output, "3 discrete and 0 continuous symmetries")) << r.output;
  r = Posevote("dataset add-object " + data.string() + " " + (dir / "box_m.ply").string() + " --scale 1 --obj-id 13");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "object 13 is already in the dataset; pass --replace")) << r.output;
  r = Posevote("dataset add-object " + data.string() + " " + (dir / "box_m.ply").string() + " --obj-id 13 --replace");
  EXPECT_EQ(r.exit_code, 1) << r.output;  // refused by the model check (metres, no --scale)
  r = Posevote("dataset add-object " + data.string() + " " + (dir / "box_m.ply").string() +
               " --scale 1 --obj-id 13 --replace --symmetry continuous:z");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "replaced object 13")) << r.output;
  EXPECT_EQ(Posevote("dataset add-object " + data.string() + " " + (dir / "box_m.ply").string() +
                     " --scale 1 --symmetry spiral:z")
                .exit_code,
            2);
  for (const char* folder : {"models", "models_eval"}) {
    const nlohmann::json info = Json(data / folder / "models_info.json");
    ASSERT_EQ(info.size(), 3u) << folder;
    EXPECT_NEAR(info["13"]["diameter"].get<double>(), 197.23, 0.01) << folder;
    EXPECT_EQ(info["13"]["symmetries_continuous"].size(), 1u) << folder;
  }
  EXPECT_EQ(Json(data / "posevote_objects.json")["objects"].size(), 3u);

  // The oracle pipeline on the dataset: every frame's two objects found and scored.
  const fs::path eval_out = dir / "eval";
  r = Posevote("eval --config " + Config("oracle.yaml") + " --dataset " + data.string() +
               " --set predictor.params.angular_noise_deg=0 --set predictor.params.outlier_fraction=0"
               " --set predictor.params.magnitude_noise=0 --no-vsd --out " + eval_out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json scores = Json(eval_out / "eval.json");
  EXPECT_EQ(scores["models_dir"], "models_eval");
  EXPECT_EQ(scores["counts"]["images"].get<int>(), 4);
  std::set<int> scored;
  for (const auto& o : scores["objects"]) {
    if (o["instances"].get<int>() == 0) continue;  // object 13 is in no scene
    scored.insert(o["obj_id"].get<int>());
    EXPECT_GT(o["add_or_adds_accuracy_01d"].get<double>(), 0.5) << o.dump();
  }
  EXPECT_TRUE(scored.count(7) == 1 && scored.count(12) == 1) << scores["objects"].dump();

  // vote-bench on the dataset's frames and objects; an id it does not have is a usage error.
  const fs::path bench = dir / "bench";
  r = Posevote("vote-bench --config " + Config("oracle.yaml") + " --dataset " + data.string() +
               " --objects 7 --voters wvwv,meanshift --out " + bench.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json rows = Json(bench / "vote_bench.json");
  EXPECT_EQ(rows["frames"].get<int>(), 4);
  ASSERT_EQ(rows["rows"].size(), 2u);
  for (const auto& row : rows["rows"]) {
    EXPECT_EQ(row["trials"].get<int>(), 4) << row.dump();  // object 7 in each of the 4 frames
    EXPECT_LT(row["kp_err_mean_mm"].get<double>(), 20.0) << row.dump();
  }
  // The dataset's models/ folder as a --models folder: the files keep their ids, and the names and
  // files they came from (its posevote_objects.json) go into the new dataset's list.
  const fs::path again = dir / "again";
  r = Posevote("synth --out " + again.string() + " --models " + (data / "models").string() +
               "/ --no-builtin --objects 13 --scenes 1 --frames 1 --width 64 --height 48");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(Contains(r.output, "skipped")) << r.output;  // models_info.json, the keypoint files
  const nlohmann::json again_objects = Json(again / "posevote_objects.json")["objects"];
  ASSERT_EQ(again_objects.size(), 1u);
  EXPECT_EQ(again_objects[0]["obj_id"], 13);
  EXPECT_EQ(again_objects[0]["name"], "box_m");
  EXPECT_EQ(again_objects[0]["source"], fs::absolute(dir / "box_m.ply").lexically_normal().string());
  EXPECT_EQ(again_objects[0]["scale"], 1.0);

  r = Posevote("vote-bench --config " + Config("oracle.yaml") + " --dataset " + data.string() + " --objects 4 --out " +
               bench.string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "has no such object (it has 7, 12, 13)")) << r.output;
  fs::remove_all(dir);
}

// eval and run check every model of the dataset they read (io::ReadDatasetModel), before the
// first frame: an off-centre model is a warning (never moved: the poses refer to its origin), a
// model in metres is refused with the file, its diameter and the fix (exit 1, bad data).
TEST(CustomObjects, EvalAndRunCheckTheDatasetsModels) {
  const fs::path dir = Models("dataset_models");
  const fs::path data = dir / "data";
  CliRun r = Posevote("synth --out " + data.string() + " --objects 4 --scenes 1 --frames 1 --width 64 --height 48");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // The pipeline's model moved 0.5 m along x by another program (plain Python on the ASCII PLY).
  const fs::path model = data / "models" / "obj_000004.ply";
  const std::string shift =
      "/usr/bin/python3 -c \"import sys; p = sys.argv[1]; lines = open(p).read().split('\\n'); "
      "n = int([l for l in lines if l.startswith('element vertex')][0].split()[2]); "
      "h = lines.index('end_header') + 1; "
      "lines[h:h + n] = [' '.join([str(float(l.split()[0]) + 500)] + l.split()[1:]) for l in lines[h:h + n]]; "
      "open(p, 'w').write('\\n'.join(lines))\" " + model.string();
  ASSERT_EQ(std::system(shift.c_str()), 0) << shift;
  const std::string eval = "eval --config " + Config("oracle.yaml") + " --dataset " + data.string() +
                           " --no-vsd --out " + (dir / "eval").string();
  r = Posevote(eval);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "warning: " + model.string() + ": the origin is 0.5 m from the bounding-box centre"))
      << r.output;
  EXPECT_TRUE(Contains(r.output, "kept: the dataset's poses refer to the file's origin")) << r.output;
  // The scoring model in metres: refused by eval (both modes) and run --dataset, before any frame.
  const fs::path eval_model = data / "models_eval" / "obj_000004.ply";
  fs::copy_file(dir / "box_m.ply", eval_model, fs::copy_options::overwrite_existing);
  const std::string refusal = eval_model.string() + ": diameter 0.1972 mm (the file read as millimetres, BOP's unit) is "
                              "under 5 mm across; the extent suggests metres (diameter 0.1972 m); models_info.json "
                              "gives 0.127 m; a dataset's models are in millimetres";
  const std::string fix = "posevote dataset add-object " + data.string() + " " + eval_model.string() +
                          " --scale 1 --obj-id 4 --replace";
  for (const std::string& command :
       {eval, "eval --results " + (dir / "none.csv").string() + " --dataset " + data.string(),
        "run --config " + Config("oracle.yaml") + " --dataset " + data.string()}) {
    r = Posevote(command);
    EXPECT_EQ(r.exit_code, 1) << command << "\n" << r.output;
    EXPECT_TRUE(Contains(r.output, refusal)) << command << "\n" << r.output;
    EXPECT_TRUE(Contains(r.output, fix)) << command << "\n" << r.output;
    EXPECT_FALSE(Contains(r.output, "images,")) << command << "\n" << r.output;  // no frame was run or scored
  }
  // The fix the message names makes the dataset usable again.
  r = Posevote("dataset add-object " + data.string() + " " + eval_model.string() + " --scale 1 --obj-id 4 --replace");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = Posevote("eval --results " + (dir / "none.csv").string() + " --dataset " + data.string());
  EXPECT_EQ(r.exit_code, 2) << r.output;  // past the models: the missing results file
  fs::remove_all(dir);
}

// Several instances of one object (issue 21): `synth --instances 3` puts three copies of the
// L-shaped block (asymmetric, so scored with ADD) in every frame; the oracle's fields through
// `instances: {max: 3}` give every instance its pose, and without it (one pose per class from
// all three copies' votes) they do not.
TEST(CustomObjects, EveryInstanceOfThreeCopiesGetsItsPose) {
  const fs::path dir = fs::temp_directory_path() / "posevote_custom_instances";
  fs::remove_all(dir);
  const fs::path data = dir / "data";
  CliRun r = Posevote("synth --out " + data.string() +
                      " --objects 1 --instances 3 --scenes 1 --frames 2 --width 320 --height 240 --seed 4");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json gt = Json(data / "test" / "000000" / "scene_gt.json");
  const nlohmann::json gt_info = Json(data / "test" / "000000" / "scene_gt_info.json");
  const double diameter_mm = Json(data / "models" / "models_info.json")["1"]["diameter"].get<double>();
  ASSERT_EQ(gt.size(), 2u);
  for (const auto& [im, instances] : gt.items()) {
    ASSERT_EQ(instances.size(), 3u) << im;
    for (std::size_t a = 0; a < 3; ++a) {
      EXPECT_EQ(instances[a]["obj_id"], 1);
      EXPECT_GT(gt_info[im][a]["px_count_visib"].get<int>(), 0) << im << " " << a;
      char mask[64];
      std::snprintf(mask, sizeof(mask), "%06d_%06zu.png", std::stoi(im), a);
      EXPECT_TRUE(fs::exists(data / "test" / "000000" / "mask_visib" / mask)) << mask;
      // Placed apart: the centres of two copies are more than half a diameter apart.
      for (std::size_t b = 0; b < a; ++b) {
        double d2 = 0;
        for (int k = 0; k < 3; ++k) {
          const double d = instances[a]["cam_t_m2c"][k].get<double>() - instances[b]["cam_t_m2c"][k].get<double>();
          d2 += d * d;
        }
        EXPECT_GT(std::sqrt(d2), 0.5 * diameter_mm) << im << ": copies " << a << " and " << b;
      }
    }
  }
  // Oracle fields with configs/oracle.yaml's noise (5° angular, 10 % outliers).
  const auto eval = [&](const std::string& extra, const fs::path& out) {
    return Posevote("eval --config " + Config("oracle.yaml") + " --dataset " + data.string() + " --no-vsd --out " +
                    out.string() + extra);
  };
  r = eval(" --set instances.max=3", dir / "eval3");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  nlohmann::json scores = Json(dir / "eval3" / "eval.json");
  ASSERT_GE(scores["instances"].size(), 5u) << scores["instances"].dump();  // the targets: visib_fract ≥ 0.1
  for (const auto& s : scores["instances"]) {
    EXPECT_TRUE(s["add_or_adds_correct"].get<bool>()) << s.dump();
    EXPECT_LT(s["add_or_adds_m"].get<double>(), 0.1e-3 * diameter_mm) << s.dump();
  }
  r = eval("", dir / "eval1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  scores = Json(dir / "eval1" / "eval.json");
  int correct = 0;
  for (const auto& s : scores["instances"]) correct += s["add_or_adds_correct"].get<bool>() ? 1 : 0;
  EXPECT_LE(correct, 2) << scores["instances"].dump();  // at most one copy per frame, by chance
  // vote-bench splits the votes as the pipeline does: one trial per copy with instances.max 3,
  // each scored against the copy it is nearest to; one per frame without.
  const auto bench = [&](const std::string& extra) {
    const CliRun b = Posevote("vote-bench --config " + Config("oracle.yaml") + " --dataset " + data.string() +
                              " --voters wvwv --out " + (dir / "bench").string() + extra);
    EXPECT_EQ(b.exit_code, 0) << b.output;
    return Json(dir / "bench" / "vote_bench.json")["rows"].at(0);
  };
  nlohmann::json row = bench(" --set instances.max=3");
  EXPECT_EQ(row["trials"].get<int>(), 6) << row.dump();
  EXPECT_EQ(row["accuracy_adds_01d"].get<double>(), 1.0) << row.dump();
  row = bench("");
  EXPECT_EQ(row["trials"].get<int>(), 2) << row.dump();
  EXPECT_LT(row["accuracy_adds_01d"].get<double>(), 1.0) << row.dump();
  // Frames ran but every estimate failed (here every instance's: a solver that takes any
  // keypoint set under 100 m across as coincident): exit 1, the reports still written.
  r = eval(" --set instances.max=3 --set solver.params.min_extent_m=100", dir / "failed");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "every one of the 6 object estimate(s) of") &&
              Contains(r.output, "failed: 6 × degenerate: solver/kabsch (object 1): source points are coincident"))
      << r.output;
  EXPECT_TRUE(fs::exists(dir / "failed" / "eval.json"));
  // The clustering needs the center field with its length.
  r = Posevote("check-config --compose " + Config("oracle.yaml") +
               " --set instances.max=3 --set predictor.params.center=false");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "instances.max: instances.max 3 clusters the predicted object centers, which needs "
                                 "'center'"))
      << r.output;
  fs::remove_all(dir);
}

// Dataset presets: detected from the folder's name, set by --preset, overridden by a flag.
TEST(CustomObjects, DatasetPresetsAndTheirOverrides) {
  const fs::path dir = fs::temp_directory_path() / "posevote_custom_presets";
  fs::remove_all(dir);
  const fs::path data = dir / "lmo";
  CliRun r = Posevote("synth --out " + data.string() + " --objects 2,4 --scenes 1 --frames 1 --width 160 --height 120");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto eval = [&](const std::string& extra) {
    return Posevote("eval --config " + Config("oracle.yaml") + " --dataset " + data.string() + " --no-vsd --out " +
                    (dir / "eval").string() + extra);
  };
  // Detected: lmo's ADD-S objects and files; its 640×480 images and 1 mm depth units are checked.
  r = eval("");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "eval: preset lmo (Occlusion LineMOD (BOP lmo); from the folder name; --preset none "
                                 "turns it off): split test, camera camera.json, targets test_targets_bop19.json, "
                                 "ADD-S objects 10,11, scored on models_eval"))
      << r.output;
  EXPECT_TRUE(Contains(r.output, "warning: preset lmo: its test images are 640×480")) << r.output;
  EXPECT_TRUE(Contains(r.output, "warning: preset lmo: its depth images are in units of 1 mm")) << r.output;
  nlohmann::json scores = Json(dir / "eval" / "eval.json");
  // The ADD-S objects in use: lmo's 10 and 11 are not here, so the can (2) and the box (4) are
  // scored with ADD, not by their models_info.json symmetries.
  EXPECT_EQ(scores["options"]["symmetric_obj_ids"], std::vector<int>{});
  EXPECT_EQ(scores["preset"], "lmo");
  EXPECT_EQ(scores["targets"], "test_targets_bop19.json");
  EXPECT_EQ(scores["models_dir"], "models_eval");
  // A flag overrides the preset's value; --preset none: models_info.json's symmetries (the can, the box).
  r = eval(" --symmetric 4");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(Json(dir / "eval" / "eval.json")["options"]["symmetric_obj_ids"], (std::vector<int>{4}));
  r = eval(" --preset none");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(Contains(r.output, "eval: preset")) << r.output;
  EXPECT_EQ(Json(dir / "eval" / "eval.json")["options"]["symmetric_obj_ids"], (std::vector<int>{2, 4}));
  // tless reads test_primesense (which this dataset lacks); --split test overrides it.
  r = eval(" --preset tless --split test");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "eval: preset tless (T-LESS (BOP tless, Primesense test images, CAD models); --preset): "
                                 "targets test_targets_bop19.json, ADD-S objects 1,2,3,"))
      << r.output;
  EXPECT_TRUE(Contains(r.output, "warning: preset tless: its test images are 720×540")) << r.output;
  EXPECT_EQ(Json(dir / "eval" / "eval.json")["split"], "test");
  r = eval(" --preset ycb");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "--preset ycb: no such preset (there are lm, lmo, mp6d, tless, ycbv, and none)"))
      << r.output;
  fs::remove_all(dir);
}

}  // namespace
