// The custom-object path of the command line (docs/datasets.md), end to end with the real
// binary: PLY files another program wrote (tests/io/make_model_plys.py) → `model check` →
// `synth --models --objects` / `dataset add-object` → `eval --config configs/oracle.yaml` and
// `vote-bench --dataset`.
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

  // --max-objects says otherwise: one object per scene.
  r = Posevote("synth --out " + (dir / "one").string() + " --models " + models.string() +
               " --no-builtin --objects 7,12 --max-objects 1 --scenes 1 --frames 1 --width 64 --height 48");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(Json(dir / "one" / "test" / "000000" / "scene_gt.json")["0"].size(), 1u);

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

}  // namespace
