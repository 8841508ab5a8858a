// Scoring BOP results against a rendered BOP dataset on disk (eval/evaluation.h): ground-truth
// poses give perfect scores, and perturbed, missing and extra estimates give the drops that
// the definitions predict (computed here by hand or from closed forms).
#include "posevote/eval/evaluation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "bop_scene_fixture.h"

#include "eval_test_constants.h"

namespace posevote::eval {
namespace {

using testing::BopSceneFixture;

using testing::kInf;

io::BopDataset Open(const BopSceneFixture& fixture) { return io::BopDataset::Open(fixture.root()).value(); }

io::BopResult& Find(std::vector<io::BopResult>& results, int scene_id, int im_id, int obj_id) {
  for (io::BopResult& r : results) {
    if (r.scene_id == scene_id && r.im_id == im_id && r.obj_id == obj_id) return r;
  }
  PV_CHECK_MSG(false, "no result " << scene_id << "/" << im_id << "/" << obj_id);
}

TEST(EvaluationTest, GroundTruthPosesScorePerfectly) {
  io::testing::TempDir dir;
  const BopSceneFixture fixture(dir.path());
  const io::BopDataset dataset = Open(fixture);
  const std::vector<io::BopResult> results = fixture.GroundTruthResults();
  const EvaluationReport report = EvaluateBopResults(dataset, results).value();

  EXPECT_TRUE(report.targets_from_file);
  EXPECT_EQ(report.images, 3);
  EXPECT_EQ(report.targets, 8);  // image (2, 4) has object 1 twice: one target, inst_count 2
  ASSERT_EQ(report.instances, fixture.num_instances()) << "every fixture instance must be ≥ 10 % visible";
  EXPECT_EQ(report.results_read, 9);
  EXPECT_EQ(report.results_scored, 9);
  EXPECT_EQ(report.results_unused, 0);
  EXPECT_EQ(report.symmetric_obj_ids, (std::vector<int>{2, 3}));
  for (const InstanceScore& s : report.instance_scores) {
    EXPECT_EQ(s.add_s_m, 0.0);
    EXPECT_EQ(s.add_or_adds_m, 0.0);
    EXPECT_TRUE(s.add_or_adds_correct);
    EXPECT_GE(s.visib_fract, 0.1);
  }
  EXPECT_EQ(report.add_s_auc_all, 100.0);
  EXPECT_EQ(report.add_or_adds_auc_all, 100.0);
  EXPECT_EQ(report.add_s_auc_average, 100.0);
  EXPECT_EQ(report.add_or_adds_auc_average, 100.0);
  EXPECT_EQ(report.add_or_adds_accuracy, 1.0);
  EXPECT_EQ(report.bop.ar_vsd, 1.0);
  EXPECT_EQ(report.bop.ar_mssd, 1.0);
  EXPECT_EQ(report.bop.ar_mspd, 1.0);
  EXPECT_EQ(report.bop.ar, 1.0);
  ASSERT_EQ(report.objects.size(), 3u);
  for (const ObjectEvaluation& o : report.objects) {
    EXPECT_EQ(o.ar, 1.0) << o.obj_id;
    EXPECT_EQ(o.add_or_adds_auc, 100.0) << o.obj_id;
    EXPECT_NEAR(o.diameter_m, fixture.diameter(o.obj_id), 1e-15);
  }
  EXPECT_EQ(report.objects[0].instances, 4);

  // The same with one thread: the result does not depend on the thread count.
  EvaluationOptions one_thread;
  one_thread.num_threads = 1;
  EXPECT_EQ(EvaluateBopResults(dataset, results, one_thread).value().bop.ar, 1.0);
}

// The keypoint error of a pipeline's estimate: the mean distance of its voted fields to the
// object's fields posed by the ground truth; for a symmetric object the smallest over its
// symmetries (a symmetric object's keypoints are defined only up to them).
TEST(EvaluationTest, KeypointErrorIsTheMinimumOverTheSymmetries) {
  io::testing::TempDir dir;
  const BopSceneFixture fixture(dir.path());
  const io::BopDataset dataset = Open(fixture);
  const std::vector<io::BopResult> results = fixture.GroundTruthResults();
  Points3d fields(3, 3);
  fields << 0.02, 0.01, 0.005, -0.01, 0.015, -0.02, 0.0, 0.0, 0.0;  // two keypoints, then the center
  const double shift = 0.003;
  const geometry::Rigid3d half_x{Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix(),
                                 Eigen::Vector3d::Zero()};
  const double turn = 0.7;  // rad about z: object 3's continuous symmetry
  const geometry::Rigid3d about_z{Eigen::AngleAxisd(turn, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
                                  Eigen::Vector3d::Zero()};
  std::vector<Points3d> voted;
  for (const io::BopResult& r : results) {
    if (r.obj_id == 1) {  // asymmetric: shifted by 3 mm along x
      voted.push_back((r.cam_from_obj.Apply(fields).rowwise() + Eigen::RowVector3d(shift, 0, 0)).eval());
    } else if (r.obj_id == 2) {  // the box: the fields of the pose turned by its 180° symmetry about x
      voted.push_back((r.cam_from_obj * half_x).Apply(fields));
    } else {  // the cylinder: turned about its axis
      voted.push_back((r.cam_from_obj * about_z).Apply(fields));
    }
  }
  EvaluationOptions options;
  options.vsd = false;
  options.result_keypoints = voted;
  for (int obj_id = 1; obj_id <= 3; ++obj_id) options.model_fields[obj_id] = fields;
  const EvaluationReport report = EvaluateBopResults(dataset, results, options).value();
  ASSERT_EQ(report.instances, fixture.num_instances());
  // Object 3's continuous symmetry is discretised (max_sym_disc_step 0.01): the nearest step is
  // within half a step of the turn, which moves a field point at radius r by at most r·step/2.
  const int steps = static_cast<int>(std::ceil(std::numbers::pi / options.max_sym_disc_step));
  const double half_step = std::numbers::pi / steps;
  double bound = 0;
  for (int f = 0; f < fields.rows(); ++f) bound += fields.row(f).head<2>().norm() * half_step / fields.rows();
  for (const InstanceScore& s : report.instance_scores) {
    if (s.obj_id == 1) {
      EXPECT_NEAR(s.keypoint_error_m, shift, 1e-12) << s.scene_id << "/" << s.im_id;
    } else if (s.obj_id == 2) {
      EXPECT_NEAR(s.keypoint_error_m, 0.0, 1e-12) << s.scene_id << "/" << s.im_id;
    } else {
      EXPECT_LE(s.keypoint_error_m, bound + 1e-12) << s.scene_id << "/" << s.im_id;
    }
  }
  EXPECT_EQ(report.keypoint_instances, report.instances);

  // Without symmetries (object 2 scored as asymmetric) the turned fields are far off: the error is
  // the mean distance of each field point to its half-turned self, 2·sqrt(y² + z²).
  options.symmetric_obj_ids = {3};
  const EvaluationReport asym = EvaluateBopResults(dataset, results, options).value();
  double expected = 0;
  for (int f = 0; f < fields.rows(); ++f) expected += 2.0 * fields.row(f).tail<2>().norm() / fields.rows();
  for (const InstanceScore& s : asym.instance_scores) {
    if (s.obj_id == 2) {
      EXPECT_NEAR(s.keypoint_error_m, expected, 1e-12);
    }
  }
}

// Brute-force MSPD of an asymmetric object: the largest 2D displacement of a vertex.
double MaxProjectedShift(const Points3f& points, const geometry::Rigid3d& a, const geometry::Rigid3d& b,
                         const geometry::CameraIntrinsics& k) {
  double worst = 0;
  for (int i = 0; i < points.rows(); ++i) {
    const Eigen::Vector3d p = points.row(i).cast<double>().transpose();
    const Eigen::Vector3d xa = a * p, xb = b * p;
    const double du = k.fx * xa.x() / xa.z() - k.fx * xb.x() / xb.z();
    const double dv = k.fy * xa.y() / xa.z() - k.fy * xb.y() / xb.z();
    worst = std::max(worst, std::hypot(du, dv));
  }
  return worst;
}

TEST(EvaluationTest, PerturbedPosesDropAsExpected) {
  io::testing::TempDir dir;
  const BopSceneFixture fixture(dir.path());
  const io::BopDataset dataset = Open(fixture);
  std::vector<io::BopResult> results = fixture.GroundTruthResults();
  // Object 1 (no symmetry, diameter d): shifted by 0.12·d in one image and 0.32·d in another.
  const double d = fixture.diameter(1);
  const double a1 = 0.12 * d, a2 = 0.32 * d;
  io::BopResult& r1 = Find(results, 1, 0, 1);
  io::BopResult& r2 = Find(results, 1, 1, 1);
  const geometry::Rigid3d truth1 = r1.cam_from_obj, truth2 = r2.cam_from_obj;
  r1.cam_from_obj.translation.x() += a1;
  r2.cam_from_obj.translation.y() += a2;
  const EvaluationReport report = EvaluateBopResults(dataset, results).value();
  const int n = fixture.num_instances(), n1 = 4;
  ASSERT_EQ(report.instances, n);

  for (const InstanceScore& s : report.instance_scores) {
    const bool first = s.scene_id == 1 && s.im_id == 0 && s.obj_id == 1;
    const bool second = s.scene_id == 1 && s.im_id == 1 && s.obj_id == 1;
    const double expected = first ? a1 : second ? a2 : 0.0;
    EXPECT_NEAR(s.add_or_adds_m, expected, 1e-12);  // ADD of a pure translation is its length
    EXPECT_LE(s.add_s_m, s.add_or_adds_m + 1e-15);
    EXPECT_EQ(s.add_or_adds_correct, !first && !second);
  }
  // YCB-Video AUC, closed form: the largest finite distance (a2) drops out.
  EXPECT_NEAR(report.add_or_adds_auc_all, 100.0 * (0.1 * n - a1) / (0.1 * n), 1e-9);
  const double auc1 = 100.0 * (0.1 * n1 - a1) / (0.1 * n1);
  EXPECT_NEAR(report.objects[0].add_or_adds_auc, auc1, 1e-9);
  EXPECT_NEAR(report.add_or_adds_auc_average, (auc1 + 200.0) / 3, 1e-9);
  EXPECT_GE(report.add_s_auc_all, report.add_or_adds_auc_all - 1e-9);
  EXPECT_NEAR(report.add_or_adds_accuracy, (n - 2.0) / n, 1e-15);

  // MSSD = ‖Δ‖: 0.12 misses θ ∈ {0.05, 0.10}, 0.32 misses θ ∈ {0.05 … 0.30}: 8 misses in 10·n.
  EXPECT_NEAR(report.bop.ar_mssd, 1.0 - 8.0 / (10.0 * n), 1e-12);
  EXPECT_NEAR(report.objects[0].ar_mssd, 1.0 - 8.0 / (10.0 * n1), 1e-12);
  // MSPD: the largest vertex displacement in pixels × 640/160.
  const Points3f& vertices = fixture.mesh(1).vertices;
  const double p1 = 4.0 * MaxProjectedShift(vertices, r1.cam_from_obj, truth1, fixture.camera());
  const double p2 = 4.0 * MaxProjectedShift(vertices, r2.cam_from_obj, truth2, fixture.camera());
  int misses = 0;
  for (double theta : BopMspdThresholds()) misses += (p1 >= theta) + (p2 >= theta);
  ASSERT_GT(misses, 0);
  EXPECT_NEAR(report.bop.ar_mspd, 1.0 - misses / (10.0 * n), 1e-12);
  // VSD: both shifted estimates lose some (τ, θ) pairs, nothing else does.
  EXPECT_LT(report.bop.ar_vsd, 1.0);
  EXPECT_GT(report.bop.ar_vsd, (n - 2.0) / n);
  EXPECT_EQ(report.objects[1].ar, 1.0);
  EXPECT_EQ(report.objects[2].ar, 1.0);
  EXPECT_NEAR(report.bop.ar, (report.bop.ar_vsd + report.bop.ar_mssd + report.bop.ar_mspd) / 3, 1e-15);
}

TEST(EvaluationTest, MissingExtraAndFarEstimates) {
  io::testing::TempDir dir;
  const BopSceneFixture fixture(dir.path());
  const io::BopDataset dataset = Open(fixture);
  std::vector<io::BopResult> results;
  for (const io::BopResult& r : fixture.GroundTruthResults()) {
    if (!(r.scene_id == 1 && r.im_id == 0 && r.obj_id == 2)) results.push_back(r);  // one missing
  }
  io::BopResult extra = Find(results, 1, 1, 3);  // a second, lower-scored estimate: not kept
  extra.score = 0.1;
  extra.cam_from_obj.translation.x() += 0.5;
  results.push_back(extra);
  io::BopResult stray = extra;  // object 2 is not in image (2, 4): not a target
  stray.scene_id = 2;
  stray.im_id = 4;
  stray.obj_id = 2;
  results.push_back(stray);
  const EvaluationReport report = EvaluateBopResults(dataset, results).value();
  const int n = fixture.num_instances();
  EXPECT_EQ(report.results_read, n + 1);
  EXPECT_EQ(report.results_scored, n - 1);
  EXPECT_EQ(report.results_unused, 2);
  // The missed instance is +∞ and still counts in n: m = n − 1 zeros.
  EXPECT_NEAR(report.add_s_auc_all, 100.0 * (n - 1.0) / n, 1e-9);
  EXPECT_NEAR(report.bop.ar, (n - 1.0) / n, 1e-12);
  EXPECT_NEAR(report.objects[1].ar, 0.5, 1e-12);  // object 2: one of two instances
  int missing = 0;
  for (const InstanceScore& s : report.instance_scores) missing += s.add_s_m == kInf;
  EXPECT_EQ(missing, 1);

  // A higher-scored far estimate displaces the right one (top inst_count by score), and the
  // shortcuts make it wrong everywhere: MSSD +∞ (‖Δt‖ ≥ d), VSD 1 (spheres apart).
  std::vector<io::BopResult> displaced = fixture.GroundTruthResults();
  io::BopResult far = Find(displaced, 1, 1, 3);
  far.score = 2.0;
  far.cam_from_obj.translation.x() += 0.3;
  displaced.push_back(far);
  const EvaluationReport r2 = EvaluateBopResults(dataset, displaced).value();
  EXPECT_EQ(r2.results_unused, 1);
  EXPECT_NEAR(r2.bop.ar_mssd, (n - 1.0) / n, 1e-12);
  EXPECT_NEAR(r2.bop.ar_vsd, (n - 1.0) / n, 1e-12);
  EXPECT_NEAR(r2.add_or_adds_accuracy, (n - 1.0) / n, 1e-12);
}

TEST(EvaluationTest, WithoutTargetsFileEveryInstanceIsATarget) {
  io::testing::TempDir dir;
  const BopSceneFixture fixture(dir.path(), /*write_targets=*/false);
  const io::BopDataset dataset = Open(fixture);
  EvaluationOptions options;
  options.symmetric_obj_ids = {1};
  options.vsd = false;
  const EvaluationReport report = EvaluateBopResults(dataset, fixture.GroundTruthResults(), options).value();
  EXPECT_FALSE(report.targets_from_file);
  EXPECT_FALSE(report.vsd_computed);
  EXPECT_EQ(report.instances, fixture.num_instances());
  EXPECT_EQ(report.symmetric_obj_ids, (std::vector<int>{1}));
  EXPECT_TRUE(report.objects[0].symmetric);
  EXPECT_FALSE(report.objects[2].symmetric);
  EXPECT_EQ(report.bop.ar_mssd, 1.0);
  EXPECT_EQ(report.bop.ar_mspd, 1.0);
  // VSD was not computed: its errors stay 1, so AR_VSD is 0.
  EXPECT_EQ(report.bop.ar_vsd, 0.0);
}

TEST(EvaluationTest, TargetOfAnUnknownObjectIsAnError) {
  io::testing::TempDir dir;
  const BopSceneFixture fixture(dir.path());
  io::testing::WriteFile(dir.path() / "test_targets_bop19.json",
                         R"([{"scene_id": 1, "im_id": 0, "obj_id": 9, "inst_count": 1}])");
  const auto report = EvaluateBopResults(Open(fixture), fixture.GroundTruthResults());
  ASSERT_FALSE(report.ok());
  EXPECT_EQ(report.status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_NE(report.status().message().find("test_targets_bop19.json"), std::string::npos);
  EXPECT_NE(report.status().message().find("[0].obj_id"), std::string::npos);
}

TEST(AccuracyCurveTest, FractionBelowEachThreshold) {
  const std::vector<double> d = {0.0, 0.02, 0.05, kInf};
  const AccuracyCurve curve = ComputeAccuracyCurve(d, 0.1, 10);
  ASSERT_EQ(curve.thresholds_m.size(), 11u);
  EXPECT_EQ(curve.accuracy[0], 0.0);   // nothing is < 0
  EXPECT_EQ(curve.accuracy[1], 0.25);  // 0.0 < 0.01
  EXPECT_EQ(curve.accuracy[3], 0.5);   // 0.02 < 0.03
  EXPECT_EQ(curve.accuracy[10], 0.75);
}

}  // namespace
}  // namespace posevote::eval
