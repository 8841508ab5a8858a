// The model sanity check (io/model_check.h) on PLY files that another program wrote
// (make_model_plys.py, plain Python: ASCII and binary little endian, metres and millimetres,
// off-centre), and the --symmetry syntax.
#include "posevote/io/model_check.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cstdlib>
#include <string>

#include "io_test_util.h"
#include "posevote/geometry/mesh.h"

namespace posevote::io {
namespace {

using testing::TempDir;

bool ModelCheckHas(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// The script's models, written once per test into `dir`.
void WriteTestModels(const TempDir& dir) {
  const std::string command = "/usr/bin/python3 " + std::string(POSEVOTE_SOURCE_DIR) +
                              "/tests/io/make_model_plys.py " + dir.path().string();
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
}

TEST(ModelCheck, AModelInMetresIsRefusedWithTheDiameterAndTheFix) {
  TempDir dir;
  WriteTestModels(dir);
  util::Result<CheckedModel> model = ReadCheckedModel(dir / "box_m.ply", {});
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  const ModelReport& r = model->report;
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), util::StatusCode::kFailedPrecondition);
  EXPECT_EQ(r.units, "metres");
  EXPECT_NEAR(r.diameter_m, 0.19723e-3, 1e-8);
  // The message names the file, the diameter found, what the extent suggests and the fix.
  const std::string message = r.status().message();
  EXPECT_TRUE(ModelCheckHas(message, (dir / "box_m.ply").string())) << message;
  EXPECT_TRUE(ModelCheckHas(message, "diameter 0.1972 mm with --scale 0.001 (the file read as millimetres) is under 5 mm"))
      << message;
  EXPECT_TRUE(ModelCheckHas(message, "the extent suggests metres (diameter 0.1972 m): pass --scale 1")) << message;
  EXPECT_TRUE(ModelCheckHas(FormatModelReport(r), "refused:")) << FormatModelReport(r);

  ModelCheckOptions metres;
  metres.scale = 1;
  metres.scale_given = true;
  model = ReadCheckedModel(dir / "box_m.ply", metres);
  ASSERT_TRUE(model.ok());
  EXPECT_TRUE(model->report.ok()) << model->report.refusal;
  EXPECT_NEAR(model->report.diameter_m, 0.19723, 1e-5);
  EXPECT_FALSE(model->report.off_centre);
  EXPECT_EQ(model->report.num_faces, 12);
  EXPECT_EQ(model->report.degenerate_faces, 0);
  // No normals in the file: computed, unit, pointing out of the corners.
  EXPECT_FALSE(model->report.normals_in_file);
  EXPECT_EQ(model->report.normals_recomputed, 8);
  EXPECT_EQ(model->report.normals_zero, 0);
  ASSERT_EQ(model->mesh.normals.rows(), 8);
  for (Eigen::Index v = 0; v < 8; ++v) {
    EXPECT_NEAR(model->mesh.normals.row(v).norm(), 1.0, 1e-6);
    EXPECT_GT(model->mesh.normals.row(v).dot(model->mesh.vertices.row(v)), 0.0);
  }
  EXPECT_GT(model->report.signed_volume_m3, 0);
  EXPECT_TRUE(ModelCheckHas(FormatModelReport(model->report), "  ok\n")) << FormatModelReport(model->report);

  // A scale given but still absurd is kept, with a warning.
  ModelCheckOptions given;
  given.scale_given = true;
  model = ReadCheckedModel(dir / "box_m.ply", given);
  ASSERT_TRUE(model.ok());
  EXPECT_TRUE(model->report.ok());
  ASSERT_FALSE(model->report.warnings.empty());
  EXPECT_TRUE(ModelCheckHas(model->report.warnings[0], "kept, since --scale was given")) << model->report.warnings[0];
}

TEST(ModelCheck, AnOffCentreBinaryScanInMillimetresIsReportedAndRepaired) {
  TempDir dir;
  WriteTestModels(dir);
  util::Result<CheckedModel> model = ReadCheckedModel(dir / "scan_mm_off.ply", {});
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  const ModelReport& r = model->report;
  EXPECT_TRUE(r.ok()) << r.refusal;
  EXPECT_EQ(r.units, "millimetres");
  EXPECT_NEAR(r.diameter_m, std::sqrt(0.08 * 0.08 + 0.04 * 0.04 + 0.03 * 0.03), 1e-6);
  EXPECT_EQ(r.num_source_faces, 14);
  EXPECT_EQ(r.degenerate_faces, 2);  // the repeated vertex and the collinear face
  EXPECT_EQ(r.num_faces, 12);
  EXPECT_EQ(model->mesh.faces.rows(), 12);
  EXPECT_EQ(r.unused_vertices, 1);
  EXPECT_TRUE(r.normals_in_file);
  EXPECT_EQ(r.normals_recomputed, 1);    // vertex 0: zero
  EXPECT_EQ(r.normals_renormalised, 8);  // the others, 2.5 long
  for (Eigen::Index v = 0; v < model->mesh.normals.rows(); ++v) {
    EXPECT_NEAR(model->mesh.normals.row(v).norm(), 1.0, 1e-6) << v;
  }
  // Vertex 0 is the (−x, −y, −z) corner: its recomputed normal points that way.
  EXPECT_LT(model->mesh.normals(0, 0), 0);
  EXPECT_LT(model->mesh.normals(0, 1), 0);
  EXPECT_LT(model->mesh.normals(0, 2), 0);
  EXPECT_TRUE(r.off_centre);
  EXPECT_FALSE(r.centred);
  EXPECT_NEAR(r.center_offset_m.x(), 0.100, 1e-6);
  EXPECT_NEAR(r.center_offset_m.y(), -0.050, 1e-6);
  EXPECT_NEAR(r.center_offset_m.z(), -0.600, 1e-6);
  EXPECT_NEAR(r.min_m.z(), -0.615, 1e-6);  // the file's frame is kept
  const std::string text = FormatModelReport(r);
  EXPECT_TRUE(ModelCheckHas(text, "from the bounding-box centre")) << text;
  EXPECT_TRUE(ModelCheckHas(text, "(100, -50, -600) mm")) << text;
  EXPECT_TRUE(ModelCheckHas(text, "--center moves the origin")) << text;
  EXPECT_TRUE(ModelCheckHas(text, "dropped 2 degenerate face(s)")) << text;
  EXPECT_TRUE(ModelCheckHas(text, "renormalised 8 normal(s)")) << text;
  EXPECT_TRUE(ModelCheckHas(text, "recomputed 1 zero or non-finite normal(s)")) << text;
  EXPECT_TRUE(ModelCheckHas(text, "1 vertices are in no face")) << text;

  ModelCheckOptions center;
  center.center = true;
  model = ReadCheckedModel(dir / "scan_mm_off.ply", center);
  ASSERT_TRUE(model.ok());
  EXPECT_TRUE(model->report.centred);
  EXPECT_TRUE(model->report.off_centre);  // what the file was
  EXPECT_LT(geometry::BoundingBoxCenter(model->mesh.vertices).norm(), 1e-6);
  EXPECT_NEAR(model->report.min_m.x(), -0.040, 1e-6);
  EXPECT_NEAR(model->report.min_m.z(), -0.015, 1e-6);
  EXPECT_NEAR(model->report.size_m.y(), 0.040, 1e-6);
  EXPECT_TRUE(ModelCheckHas(FormatModelReport(model->report), "moved the origin there (--center)"));
}

// A dataset's model (what eval, run and vote-bench read): millimetres, never rescaled or moved;
// models_info.json's diameter decides whether an odd extent is what the dataset means.
TEST(ModelCheck, ADatasetModelIsCheckedButNeverRescaledOrMoved) {
  TempDir dir;
  WriteTestModels(dir);
  std::filesystem::create_directories(dir / "data" / "models");
  const std::filesystem::path metres = dir / "data" / "models" / "obj_000003.ply";
  std::filesystem::copy_file(dir / "box_m.ply", metres);
  BopModelInfo info;
  info.obj_id = 3;
  info.diameter_m = 0.19723;  // models_info.json in millimetres, the file in metres: a mix-up
  util::Result<CheckedModel> model = ReadDatasetModel(metres, info);
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), util::StatusCode::kFailedPrecondition);
  const std::string message = model.status().message();
  EXPECT_TRUE(ModelCheckHas(message, metres.string() + ": diameter 0.1972 mm (the file read as millimetres, "
                                                       "BOP's unit) is under 5 mm across"))
      << message;
  EXPECT_TRUE(ModelCheckHas(message, "the extent suggests metres (diameter 0.1972 m); models_info.json gives 0.1972 m"))
      << message;
  EXPECT_TRUE(ModelCheckHas(message, "`posevote dataset add-object " + (dir / "data").string() + " " +
                                         metres.string() + " --scale 1 --obj-id 3 --replace`"))
      << message;
  EXPECT_FALSE(ModelCheckHas(message, "pass --scale")) << message;  // eval and run have no --scale

  info.diameter_m = 0.19723e-3;  // the dataset says the object is that small: kept, with a warning
  model = ReadDatasetModel(metres, info);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  ASSERT_EQ(model->report.warnings.size(), 1u);
  EXPECT_TRUE(ModelCheckHas(model->report.warnings[0], "kept, since models_info.json gives the same diameter"))
      << model->report.warnings[0];

  // Off-centre: reported with its offset, not moved (the dataset's poses refer to this origin);
  // the degenerate faces dropped and the normals repaired as for any model.
  info.obj_id = 5;
  info.diameter_m = 0.0943;
  model = ReadDatasetModel(dir / "scan_mm_off.ply", info);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  const ModelReport& r = model->report;
  EXPECT_FALSE(r.centred);
  EXPECT_TRUE(r.off_centre);
  EXPECT_NEAR(geometry::BoundingBoxCenter(model->mesh.vertices).z(), -0.600, 1e-6);
  EXPECT_EQ(r.degenerate_faces, 2);
  EXPECT_EQ(model->mesh.faces.rows(), 12);
  EXPECT_EQ(r.normals_renormalised, 8);
  const std::string text = FormatModelReport(r);
  EXPECT_TRUE(ModelCheckHas(text, "(100, -50, -600) mm); kept: the dataset's poses refer to the file's origin")) << text;
  EXPECT_FALSE(ModelCheckHas(text, "--center")) << text;
}

TEST(ModelCheck, InwardWindingAndNoUnitAreReported) {
  TempDir dir;
  WriteTestModels(dir);
  util::Result<CheckedModel> inward = ReadCheckedModel(dir / "inward_mm.ply", {});
  ASSERT_TRUE(inward.ok());
  EXPECT_TRUE(inward->report.ok());
  EXPECT_LT(inward->report.signed_volume_m3, 0);
  EXPECT_TRUE(ModelCheckHas(FormatModelReport(inward->report), "wound inwards")) << FormatModelReport(inward->report);

  util::Result<CheckedModel> speck = ReadCheckedModel(dir / "speck.ply", {});
  ASSERT_TRUE(speck.ok());
  EXPECT_FALSE(speck->report.ok());
  EXPECT_EQ(speck->report.units, "");
  EXPECT_TRUE(ModelCheckHas(speck->report.refusal, "pass --scale S with the metres per file unit")) << speck->report.refusal;

  // A bad scale is the caller's error; an unreadable file is ReadPly's.
  ModelCheckOptions zero;
  zero.scale = 0;
  EXPECT_EQ(ReadCheckedModel(dir / "speck.ply", zero).status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadCheckedModel(dir / "missing.ply", {}).status().code(), util::StatusCode::kNotFound);
}

TEST(ModelCheck, EveryFaceDegenerateIsRefused) {
  MeshData mesh;
  mesh.vertices.resize(3, 3);
  mesh.vertices << 0, 0, 0, 0.05f, 0, 0, 0.1f, 0, 0;  // collinear
  mesh.faces.resize(1, 3);
  mesh.faces << 0, 1, 2;
  mesh.num_source_faces = 1;
  const ModelReport r = CheckModel(mesh, ModelCheckOptions{1.0, true}, "line.ply");
  EXPECT_FALSE(r.ok());
  EXPECT_TRUE(ModelCheckHas(r.refusal, "no face is left")) << r.refusal;
}

TEST(ModelCheck, NormalsThatStayZeroAreCounted) {
  // A triangle repeated with the opposite winding (as scans have) and a vertex in no face.
  MeshData mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << 0, 0, 0, 0.05f, 0, 0, 0, 0.05f, 0, 0, 0, 0.05f;
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 1, 2, 0, 2, 1;
  mesh.num_source_faces = 2;
  const ModelReport r = CheckModel(mesh, ModelCheckOptions{1.0, true}, "folded.ply");
  EXPECT_TRUE(r.ok()) << r.refusal;
  EXPECT_EQ(r.normals_zero, 4);
  EXPECT_EQ(r.unused_vertices, 1);
  EXPECT_TRUE(ModelCheckHas(FormatModelReport(r), "4 normal(s) are zero")) << FormatModelReport(r);
}

TEST(ModelCheck, SymmetrySpecsBecomeBopSymmetries) {
  BopModelInfo info;
  ASSERT_TRUE(ParseSymmetrySpecs({"discrete:x180", "discrete:y180"}, info).ok());
  ASSERT_EQ(info.symmetries_discrete.size(), 3u);  // the group: x, y and z turns by 180°
  bool z_turn = false;
  for (const geometry::Rigid3d& s : info.symmetries_discrete) {
    EXPECT_NEAR((s.rotation.transpose() * s.rotation - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
    z_turn = z_turn || (s.rotation - Eigen::Vector3d(-1, -1, 1).asDiagonal().toDenseMatrix()).norm() < 1e-12;
    for (int i = 0; i < 9; ++i) EXPECT_EQ(s.rotation.data()[i], std::round(s.rotation.data()[i]));  // snapped
  }
  EXPECT_TRUE(z_turn);
  ASSERT_TRUE(ParseSymmetrySpecs({"discrete:z60", "discrete:x180"}, info).ok());
  EXPECT_EQ(info.symmetries_discrete.size(), 11u);  // D6 without the identity (built-in hex_prism's)
  ASSERT_TRUE(ParseSymmetrySpecs({"continuous:0,0,2", "discrete:x180"}, info).ok());
  ASSERT_EQ(info.symmetries_continuous.size(), 1u);
  EXPECT_EQ(info.symmetries_continuous[0].axis, Eigen::Vector3d::UnitZ());
  EXPECT_EQ(info.symmetries_discrete.size(), 1u);
  ASSERT_TRUE(ParseSymmetrySpecs({"discrete:1,1,0:90"}, info).ok());
  EXPECT_EQ(info.symmetries_discrete.size(), 3u);
  EXPECT_NEAR((info.symmetries_discrete[0].rotation * Eigen::Vector3d(1, 1, 0) - Eigen::Vector3d(1, 1, 0)).norm(), 0,
              1e-12);
  ASSERT_TRUE(ParseSymmetrySpecs({}, info).ok());
  EXPECT_FALSE(info.symmetric());

  for (const char* bad : {"discrete:z7", "discrete:z0", "discrete:w90", "discrete:z", "continuous:", "continuous:0,0,0",
                          "mirror:x", "discrete:1,2:90", "discrete:zninety"}) {
    const util::Status status = ParseSymmetrySpecs({bad}, info);
    EXPECT_EQ(status.code(), util::StatusCode::kInvalidArgument) << bad;
    EXPECT_TRUE(ModelCheckHas(status.message(), std::string("'") + bad + "'")) << status.message();
  }
  // Two axes whose turns generate no finite group.
  EXPECT_EQ(ParseSymmetrySpecs({"discrete:z90", "discrete:1,1,1:90"}, info).code(), util::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace posevote::io

// dataset add-object's core (io/dataset_objects.h): into an empty folder, then a second object,
// a taken id, --replace; read back by the BOP and pipeline readers.
#include "posevote/io/dataset_objects.h"
#include "posevote/io/keypoints.h"
#include "posevote/pipeline/dataset.h"

namespace posevote::io {
namespace {

TEST(AddObject, ModelsModelsEvalKeypointsAndTheObjectList) {
  TempDir dir;
  WriteTestModels(dir);
  const std::filesystem::path root = dir / "dataset";
  std::filesystem::create_directories(root);
  ModelCheckOptions metres;
  metres.scale = 1;
  metres.scale_given = true;
  util::Result<CheckedModel> box = ReadCheckedModel(dir / "box_m.ply", metres);
  ASSERT_TRUE(box.ok());
  AddObjectOptions options;
  options.symmetries = {"discrete:x180", "discrete:y180"};
  util::Result<AddObjectSummary> added = AddObjectToDataset(root, *box, cv::Mat(), options);
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  EXPECT_EQ(added->obj_id, 1);  // the first id of an empty dataset
  EXPECT_TRUE(added->eval_models);

  ModelCheckOptions center;
  center.center = true;
  util::Result<CheckedModel> scan = ReadCheckedModel(dir / "scan_mm_off.ply", center);
  ASSERT_TRUE(scan.ok());
  options = {};
  options.num_keypoints = 6;
  added = AddObjectToDataset(root, *scan, cv::Mat(), options);
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  EXPECT_EQ(added->obj_id, 2);  // the largest id + 1
  // Both folders list both objects, in millimetres, with the symmetries given.
  for (const char* folder : {"models", "models_eval"}) {
    util::Result<std::map<int, BopModelInfo>> infos = ReadBopModelsInfo(root / folder / "models_info.json");
    ASSERT_TRUE(infos.ok()) << infos.status().ToString();
    ASSERT_EQ(infos->size(), 2u);
    EXPECT_NEAR(infos->at(1).diameter_m, 0.19723, 1e-5);
    EXPECT_EQ(infos->at(1).symmetries_discrete.size(), 3u);
    EXPECT_EQ(infos->at(1).posevote_source, std::filesystem::absolute(dir / "box_m.ply").lexically_normal().string());
    EXPECT_NEAR(infos->at(2).min_m.x(), -0.040, 1e-6);  // centred
    EXPECT_NEAR(infos->at(2).size_m.z(), 0.030, 1e-6);
    util::Result<MeshData> mesh = ReadPly(root / folder / "obj_000002.ply", {0.001, true});
    ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
    EXPECT_LT(geometry::BoundingBoxCenter(mesh->vertices).norm(), 1e-6);
    if (std::string(folder) == "models") {
      EXPECT_EQ(mesh->faces.rows(), 12);  // the degenerate faces are gone
    }
  }
  // models_eval: the same 80 × 40 × 30 mm box, resampled: no edge longer than 5 % of the diameter
  // (4.72 mm), every vertex on the box's surface, the same area; the density itself is
  // MeshTest.SplitLongEdgesSpreadsVerticesUniformlyOverTheSurface's.
  util::Result<MeshData> eval_mesh = ReadPly(root / "models_eval" / "obj_000002.ply", {0.001, true});
  ASSERT_TRUE(eval_mesh.ok()) << eval_mesh.status().ToString();
  const double max_edge = kEvalModelMaxEdgeFraction * std::sqrt(0.08 * 0.08 + 0.04 * 0.04 + 0.03 * 0.03);
  EXPECT_GT(eval_mesh->vertices.rows(), 200);
  for (Eigen::Index v = 0; v < eval_mesh->vertices.rows(); ++v) {
    const Eigen::Vector3d p = eval_mesh->vertices.row(v).cast<double>().transpose();
    const Eigen::Vector3d on = (p.cwiseAbs() - Eigen::Vector3d(0.040, 0.020, 0.015)).cwiseAbs();
    EXPECT_LT(on.minCoeff(), 1e-6) << p.transpose();  // on one of the faces (mm in ASCII: 1e-6 m)
  }
  for (Eigen::Index f = 0; f < eval_mesh->faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const float edge = (eval_mesh->vertices.row(eval_mesh->faces(f, k)) -
                          eval_mesh->vertices.row(eval_mesh->faces(f, (k + 1) % 3)))
                             .norm();
      EXPECT_LE(edge, max_edge * (1 + 1e-5)) << "face " << f;
    }
  }
  const geometry::TriangleMesh eval_surface{eval_mesh->vertices, eval_mesh->faces};
  // Relative 1e-5: the ASCII file's millimetres carry about 1e-6 relative rounding per coordinate.
  const double box_area = 2 * (0.08 * 0.04 + 0.08 * 0.03 + 0.04 * 0.03);
  EXPECT_NEAR(geometry::SurfaceArea(eval_surface), box_area, 1e-5 * box_area);
  // The pipeline's reader takes the keypoint files as they are.
  util::Result<pipeline::ObjectSet> objects = pipeline::LoadObjectModels(root / "models", 8);
  EXPECT_EQ(objects.status().code(), util::StatusCode::kInvalidArgument);  // object 2 has 6 keypoints
  util::Result<KeypointSet> keypoints = ReadKeypointsJson(root / "models" / "obj_000002_keypoints.json");
  ASSERT_TRUE(keypoints.ok());
  EXPECT_EQ(keypoints->obj_id, 2);
  EXPECT_EQ(keypoints->keypoints.rows(), 6);
  util::Result<std::vector<DatasetObject>> list = ReadDatasetObjects(root);
  ASSERT_TRUE(list.ok()) << list.status().ToString();
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[0].name, "box_m");
  EXPECT_EQ((*list)[0].scale, 1.0);
  EXPECT_FALSE((*list)[0].centred);
  EXPECT_EQ((*list)[1].source, std::filesystem::absolute(dir / "scan_mm_off.ply").lexically_normal().string());
  EXPECT_TRUE((*list)[1].centred);

  // A taken id is refused, --replace replaces it (8 keypoints now, so the set loads).
  options.obj_id = 2;
  EXPECT_EQ(AddObjectToDataset(root, *scan, cv::Mat(), options).status().code(), util::StatusCode::kAlreadyExists);
  options.replace = true;
  options.num_keypoints = 8;
  added = AddObjectToDataset(root, *scan, cv::Mat(), options);
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  EXPECT_TRUE(added->replaced);
  objects = pipeline::LoadObjectModels(root / "models", 8);
  ASSERT_TRUE(objects.ok()) << objects.status().ToString();
  EXPECT_EQ(objects->size(), 2u);
  EXPECT_EQ(ReadDatasetObjects(root)->size(), 2u);

  // A refused model and a bad symmetry write nothing.
  util::Result<CheckedModel> refused = ReadCheckedModel(dir / "box_m.ply", {});
  ASSERT_TRUE(refused.ok());
  EXPECT_EQ(AddObjectToDataset(root, *refused, cv::Mat(), {}).status().code(), util::StatusCode::kFailedPrecondition);
  AddObjectOptions bad;
  bad.symmetries = {"discrete:q90"};
  EXPECT_EQ(AddObjectToDataset(root, *box, cv::Mat(), bad).status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadBopModelsInfo(root / "models" / "models_info.json")->size(), 2u);

  // A dataset with models/ but no models_eval/ keeps it that way.
  std::filesystem::remove_all(root / "models_eval");
  added = AddObjectToDataset(root, *box, cv::Mat(), {});
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  EXPECT_EQ(added->obj_id, 3);
  EXPECT_FALSE(added->eval_models);
  EXPECT_FALSE(std::filesystem::exists(root / "models_eval"));
}

TEST(AddObject, ObjIdFromTheFileName) {
  EXPECT_EQ(ObjIdFromModelFileName("/a/obj_000012.ply"), 12);
  EXPECT_EQ(ObjIdFromModelFileName("obj_7.ply"), 7);
  EXPECT_EQ(ObjIdFromModelFileName("obj_.ply"), -1);
  EXPECT_EQ(ObjIdFromModelFileName("obj_12a.ply"), -1);
  EXPECT_EQ(ObjIdFromModelFileName("bunny.ply"), -1);
  EXPECT_EQ(ObjIdFromModelFileName("obj_000012.obj"), -1);
}

}  // namespace
}  // namespace posevote::io
