// Training (nn/loss.h, nn/targets.h, nn/trainer.h): the loss against a hand computation, the
// targets against the ground-truth geometry, a few seeded training steps that lower the loss,
// and a resumed run that continues exactly as the uninterrupted one.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <opencv2/core.hpp>

#include "posevote/nn/runtime.h"
#include "posevote/nn/input.h"
#include "posevote/nn/loss.h"
#include "posevote/nn/targets.h"
#include "posevote/nn/trainer.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/synth/scene.h"
#include "small_world.h"

namespace posevote::nn {
namespace {

namespace fs = std::filesystem;

// ---- loss ----------------------------------------------------------------------------------

TEST(LossTest, FocalLossMatchesHandComputation) {
  // B = 1, C = 2, N = 2 with logits chosen so the softmax is known in closed form.
  const at::Tensor logits = torch::tensor({{{0.0f, 1.0f}, {std::log(3.0f), 0.0f}}});  // 1×2×2
  const at::Tensor labels = torch::tensor({{1, 0}}, torch::kLong);
  // point 0: logits (0, ln 3) → p(class 1) = 3/4; point 1: logits (1, 0) → p(class 0) = e/(e+1).
  const double p0 = 0.75, p1 = std::exp(1.0) / (std::exp(1.0) + 1.0);
  const double expected = 0.5 * (-(1 - p0) * (1 - p0) * std::log(p0) - (1 - p1) * (1 - p1) * std::log(p1));
  EXPECT_NEAR(FocalLoss(logits, labels, 2.0).item<double>(), expected, 1e-6);
  // γ = 0 is the mean cross-entropy.
  EXPECT_NEAR(FocalLoss(logits, labels, 0.0).item<double>(), 0.5 * (-std::log(p0) - std::log(p1)), 1e-6);
}

TEST(LossTest, OffsetLossMatchesHandComputation) {
  // B = 1, F = 1, N = 3; points 0 and 2 are foreground.
  const at::Tensor pred = torch::tensor({{{{0.1f, 0.0f, -0.2f}, {5.0f, 5.0f, 5.0f}, {0.0f, 0.3f, 0.0f}}}});
  const at::Tensor target = torch::tensor({{{{0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 0.0f}, {0.0f, 0.1f, 0.1f}}}});
  const at::Tensor conf = torch::tensor({{{0.5f, 0.9f, 0.25f}}});
  const at::Tensor labels = torch::tensor({{3, 0, 1}}, torch::kLong);
  const double w = 0.01;
  // Σ_i Σ_d (c_i |Δ| − w log c_i) / (|F| + 1e-3), by hand:
  const double point0 = 0.5 * (0.1 + 0.0 + 0.2) - 3 * w * std::log(0.5);
  const double point2 = 0.25 * (0.0 + 0.2 + 0.1) - 3 * w * std::log(0.25);
  const double expected = (point0 + point2) / (2 + 1e-3);
  const at::Tensor l = ConfidenceOffsetLoss(pred, conf, target, labels, w);
  ASSERT_EQ(l.sizes(), (std::vector<int64_t>{1, 1}));
  EXPECT_NEAR(l.item<double>(), expected, 1e-6);
}

TEST(LossTest, TotalIsWeightedSumOverBatchAndFieldsAndGradientsFlow) {
  torch::manual_seed(3);
  const int64_t b = 2, c = 3, f = 3, n = 5;  // K = 2 keypoints + center
  VectorFieldHead::Output out;
  out.seg_logits = torch::randn({b, c, n}).requires_grad_(true);
  out.offsets = torch::randn({b, f, n, 3}).requires_grad_(true);
  const at::Tensor raw_conf = torch::randn({b, f, n}).requires_grad_(true);
  out.confidences = torch::sigmoid(raw_conf);
  LossTargets targets{torch::tensor({{0, 1, 2, 1, 0}, {2, 2, 0, 0, 0}}, torch::kLong), torch::randn({b, f, n, 3})};
  pipeline::LossOptions options;  // 2 / 1 / 1, w = 0.01
  const LossTerms t = ComputeLoss(out, targets, options);
  // Independent sums: per (b, f) over foreground points.
  double kp = 0, ctr = 0;
  for (int64_t bi = 0; bi < b; ++bi) {
    for (int64_t fi = 0; fi < f; ++fi) {
      double sum = 0, count = 0;
      for (int64_t i = 0; i < n; ++i) {
        if (targets.labels[bi][i].item<int64_t>() == 0) continue;
        count += 1;
        const double ci = std::clamp(out.confidences[bi][fi][i].item<double>(), 1e-7, 1 - 1e-7);
        for (int d = 0; d < 3; ++d) {
          sum += ci * std::abs(out.offsets[bi][fi][i][d].item<double>() - targets.offsets[bi][fi][i][d].item<double>()) -
                 0.01 * std::log(ci);
        }
      }
      (fi < f - 1 ? kp : ctr) += sum / (count + 1e-3);
    }
  }
  EXPECT_NEAR(t.kp.item<double>(), kp, 1e-4);
  EXPECT_NEAR(t.ctr.item<double>(), ctr, 1e-4);
  EXPECT_NEAR(t.total.item<double>(), 2 * t.seg.item<double>() + kp + ctr, 1e-4);
  t.total.backward();
  for (const at::Tensor& g : {out.seg_logits.grad(), out.offsets.grad(), raw_conf.grad()}) {
    ASSERT_TRUE(g.defined());
    EXPECT_GT(g.abs().sum().item<double>(), 0);
  }
  // Background points carry no offset gradient.
  EXPECT_EQ(out.offsets.grad()[0][0][0].abs().sum().item<double>(), 0.0);
}

// ---- a tiny synthetic world ------------------------------------------------------------------

// SmallScene, SmallPreprocess, SmallSet: small_world.h.

TEST(TargetsTest, OffsetsAreGroundTruthGeometry) {
  const TrainingSet set = SmallSet(1);
  const pipeline::Frame frame = set.LoadFrame(0).value();
  const pipeline::Observation obs = pipeline::PreprocessFrame(frame, SmallPreprocess()).value();
  const PointTargets t = ComputePointTargets(frame, obs, set.objects(), 8).value();
  ASSERT_EQ(t.offsets.size(), 9u);
  EXPECT_GT(t.num_foreground(), 20);
  int checked = 0;
  for (int i = 0; i < obs.points.rows(); ++i) {
    const int label = t.labels[i];
    // The label is the label map's id at the point's pixel.
    EXPECT_EQ(label, frame.label_map.at<int>(obs.pixel_index[i] / frame.depth.cols, obs.pixel_index[i] % frame.depth.cols));
    if (label == 0) {
      for (int f = 0; f < 9; ++f) EXPECT_EQ(t.offsets[f].row(i).norm(), 0.0f);
      continue;
    }
    const pipeline::ObjectModel& model = set.objects().at(label);
    const geometry::Rigid3d* pose = nullptr;
    for (const auto& gt : frame.ground_truth) {
      if (gt.obj_id == label) pose = &gt.cam_from_obj;
    }
    ASSERT_NE(pose, nullptr);
    // Point + (−offset) must be the posed keypoint: x_kp = R kp + t, and the center.
    for (int f = 0; f < 9; ++f) {
      const Eigen::Vector3d kp = f < 8 ? Eigen::Vector3d(model.keypoints.row(f).transpose()) : model.center;
      const Eigen::Vector3d posed = pose->rotation * kp + pose->translation;
      const Eigen::Vector3d back = obs.points.row(i).cast<double>().transpose() - t.offsets[f].row(i).cast<double>().transpose();
      EXPECT_LT((back - posed).norm(), 1e-5);
    }
    // The point lies on the object's surface: in the object frame, it is near a model vertex.
    const Eigen::Vector3d local = pose->rotation.transpose() * (obs.points.row(i).cast<double>().transpose() - pose->translation);
    EXPECT_LT(local.norm(), model.radius + 0.01);
    ++checked;
  }
  EXPECT_GT(checked, 20);
}

// Poses that differ by a symmetry of the object look the same, so with canonical_symmetries they
// get the same targets (those of the equivalent pose with the largest rotation trace); without,
// their keypoint targets differ.
TEST(TargetsTest, CanonicalSymmetriesGiveEquivalentPosesTheSameTargets) {
  const TrainingSet set = SmallSet(1);
  const pipeline::Frame frame = set.LoadFrame(0).value();
  const pipeline::Observation obs = pipeline::PreprocessFrame(frame, SmallPreprocess()).value();
  pipeline::ObjectSet objects = set.objects();
  // The 4-fold turns about z (a group, as an object's symmetries are).
  const auto about_z = [](double angle) {
    geometry::Rigid3d r;
    r.rotation = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    return r;
  };
  for (auto& [id, model] : objects) model.symmetries = {geometry::Rigid3d(), about_z(0.5 * M_PI), about_z(M_PI), about_z(1.5 * M_PI)};
  const geometry::Rigid3d quarter_z = about_z(0.5 * M_PI);
  // The same frame with every pose turned by one of the (declared) symmetries.
  pipeline::Frame turned = frame;
  for (auto& gt : turned.ground_truth) gt.cam_from_obj = gt.cam_from_obj * quarter_z;
  const PointTargets a = ComputePointTargets(frame, obs, objects, 8, true).value();
  const PointTargets b = ComputePointTargets(turned, obs, objects, 8, true).value();
  const PointTargets raw_a = ComputePointTargets(frame, obs, objects, 8, false).value();
  const PointTargets raw_b = ComputePointTargets(turned, obs, objects, 8, false).value();
  ASSERT_GT(a.num_foreground(), 20);
  double raw_difference = 0;
  for (int f = 0; f < 9; ++f) {
    EXPECT_LT((a.offsets[f] - b.offsets[f]).cwiseAbs().maxCoeff(), 1e-5f) << "field " << f;
    raw_difference = std::max(raw_difference, static_cast<double>((raw_a.offsets[f] - raw_b.offsets[f]).cwiseAbs().maxCoeff()));
  }
  EXPECT_GT(raw_difference, 1e-3);
  // The chosen pose: among pose∘S, the one with the largest trace, computed here independently.
  for (const auto& gt : frame.ground_truth) {
    const geometry::Rigid3d chosen = CanonicalSymmetricPose(gt.cam_from_obj, objects.at(gt.obj_id).symmetries);
    double best = -1e9;
    for (const auto& s : objects.at(gt.obj_id).symmetries) best = std::max(best, (gt.cam_from_obj.rotation * s.rotation).trace());
    EXPECT_NEAR(chosen.rotation.trace(), best, 1e-12);
    EXPECT_LT((chosen.translation - gt.cam_from_obj.translation).norm(), 1e-12);  // symmetries through the origin
  }
  // No symmetries: the pose itself.
  const geometry::Rigid3d p = frame.ground_truth.front().cam_from_obj;
  EXPECT_EQ(CanonicalSymmetricPose(p, {}).rotation, p.rotation);
}

// Two copies of one object 0.1 m apart; a point of copy A lies nearer copy B's center. The
// instance mask gives it A's targets; without a mask, the nearest center (B) is the rule.
TEST(TargetsTest, SeveralInstancesTakeTheirOwnInstanceFromTheMask) {
  pipeline::ObjectModel model;
  model.obj_id = 4;
  model.name = "obj_000004";
  model.keypoints.resize(2, 3);
  model.keypoints << 0.02, 0.0, 0.0, 0.0, 0.03, 0.0;
  model.center = Eigen::Vector3d(0.0, 0.0, 0.01);
  const pipeline::ObjectSet objects{{4, model}};
  pipeline::Frame frame;
  frame.frame_id = "000000/000000";
  geometry::Rigid3d a, b;
  a.translation = Eigen::Vector3d(0.0, 0.0, 0.5);
  b.rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  b.translation = Eigen::Vector3d(0.1, 0.0, 0.5);
  frame.ground_truth = {{4, a}, {4, b}};
  pipeline::Observation obs;
  obs.points.resize(3, 3);
  obs.points << 0.07f, 0.0f, 0.51f,  // copy A's (mask 1), nearer B's center (0.1, 0, 0.51)
      0.09f, 0.01f, 0.5f,            // copy B's (mask 2)
      0.0f, 0.0f, 0.3f;              // background
  obs.gt_labels = {4, 4, 0};
  obs.gt_instances = {1, 2, 0};
  const auto expect_targets_of = [&](const PointTargets& t, int i, const geometry::Rigid3d& pose) {
    const Points3d fields = model.FieldPoints(true);
    for (int f = 0; f < 3; ++f) {
      const Eigen::Vector3d posed = pose.rotation * fields.row(f).transpose() + pose.translation;
      const Eigen::Vector3d want = obs.points.row(i).cast<double>().transpose() - posed;
      EXPECT_LT((t.offsets[f].row(i).cast<double>().transpose() - want).norm(), 1e-6) << "point " << i << " field " << f;
    }
  };
  const PointTargets masked = ComputePointTargets(frame, obs, objects, 2).value();
  expect_targets_of(masked, 0, a);
  expect_targets_of(masked, 1, b);
  EXPECT_EQ(masked.offsets[0].row(2).norm(), 0.0f);
  obs.gt_instances.clear();
  const PointTargets nearest = ComputePointTargets(frame, obs, objects, 2).value();
  expect_targets_of(nearest, 0, b);
  expect_targets_of(nearest, 1, b);
}

TEST(TargetsTest, MissingLabelMapIsAnError) {
  const TrainingSet set = SmallSet(1);
  pipeline::Frame frame = set.LoadFrame(0).value();
  frame.label_map = cv::Mat();
  const pipeline::Observation obs = pipeline::PreprocessFrame(frame, SmallPreprocess()).value();
  const auto t = ComputePointTargets(frame, obs, set.objects(), 8);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("label map"), std::string::npos);
  EXPECT_FALSE(ComputePointTargets(SmallSet(1).LoadFrame(0).value(),
                                   pipeline::PreprocessFrame(SmallSet(1).LoadFrame(0).value(), SmallPreprocess()).value(),
                                   set.objects(), 4)
                   .ok());
}

TEST(AugmentTest, SeededAndKeepsGeometry) {
  const TrainingSet set = SmallSet(1);
  pipeline::Frame a = set.LoadFrame(0).value(), b = set.LoadFrame(0).value(), c = set.LoadFrame(0).value();
  const pipeline::Frame original = set.LoadFrame(0).value();
  pipeline::AugmentOptions options;
  options.background_prob = 1.0;
  AugmentFrame(a, options, 7);
  AugmentFrame(b, options, 7);
  AugmentFrame(c, options, 8);
  EXPECT_EQ(cv::norm(a.rgb, b.rgb, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.depth, b.depth, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a.rgb, c.rgb, cv::NORM_L1), 0.0);
  // Depth noise keeps the valid set; the original frame's buffers are untouched.
  EXPECT_EQ(cv::countNonZero(a.depth > 0), cv::countNonZero(original.depth > 0));
  EXPECT_EQ(cv::norm(set.LoadFrame(0).value().rgb, original.rgb, cv::NORM_INF), 0.0);
  EXPECT_LT(cv::norm(a.depth, original.depth, cv::NORM_INF), 0.05);
}

TEST(ScheduleTest, CyclicLrIsTriangular) {
  EXPECT_DOUBLE_EQ(CyclicLearningRate(0, 10, 1e-5, 1e-3), 1e-5);
  EXPECT_NEAR(CyclicLearningRate(10, 10, 1e-5, 1e-3), 1e-3, 1e-12);
  EXPECT_NEAR(CyclicLearningRate(5, 10, 0.0, 1.0), 0.5, 1e-12);
  EXPECT_NEAR(CyclicLearningRate(15, 10, 0.0, 1.0), 0.5, 1e-12);
  EXPECT_NEAR(CyclicLearningRate(20, 10, 0.0, 1.0), 0.0, 1e-12);
  EXPECT_NEAR(CyclicLearningRate(25, 10, 0.0, 1.0), 0.5, 1e-12);
}

// ---- training ------------------------------------------------------------------------------

// PointMlp (a small per-point network with BatchNorm): small_world.h.

TrainableModel MakeModel(std::uint64_t seed) {
  torch::manual_seed(seed);
  PointMlp net(3, 9);
  return Trainable(net, [net](const NetworkInput& in) mutable { return net->forward(in); }, 3);
}

pipeline::TrainOptions FastOptions(int epochs) {
  pipeline::TrainOptions o;
  o.epochs = epochs;
  o.batch_size = 2;
  o.base_lr = 1e-3, o.max_lr = 1e-2;
  o.lr_cycles = 1;
  o.seed = 5;
  o.loader_threads = 2;
  return o;
}

fs::path FreshDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("posevote_train_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  return dir;
}

std::vector<StepRecord> RunTraining(const TrainingSet& set, const fs::path& dir, int epochs, bool resume,
                                    std::uint64_t init_seed = 11,
                                    pipeline::TrainPrecision precision = pipeline::TrainPrecision::kFloat32) {
  TrainableModel model = MakeModel(init_seed);
  pipeline::TrainOptions options = FastOptions(epochs);
  options.precision = precision;
  auto trainer = Trainer::Create(model, options, SmallPreprocess(), set, dir);
  EXPECT_TRUE(trainer.ok()) << trainer.status().ToString();
  std::vector<StepRecord> steps;
  TrainerCallbacks cb;
  cb.on_step = [&](const StepRecord& r) { steps.push_back(r); };
  auto summary = trainer.value()->Run(resume, cb);
  EXPECT_TRUE(summary.ok()) << summary.status().ToString();
  return steps;
}

TEST(TrainerTest, SeededStepsLowerTheLossDeterministically) {
  const TrainingSet set = SmallSet(4);
  const fs::path a = FreshDir("a"), b = FreshDir("b");
  const std::vector<StepRecord> run_a = RunTraining(set, a, 6, false);
  const std::vector<StepRecord> run_b = RunTraining(set, b, 6, false);
  ASSERT_EQ(run_a.size(), 12u);
  ASSERT_EQ(run_b.size(), 12u);
  for (std::size_t i = 0; i < run_a.size(); ++i) EXPECT_EQ(run_a[i].total, run_b[i].total) << "step " << i;
  const double first = (run_a[0].total + run_a[1].total) / 2, last = (run_a[10].total + run_a[11].total) / 2;
  EXPECT_LT(last, 0.8 * first);
  // CSV: a header and one row per step.
  std::ifstream csv(a / "steps.csv");
  int lines = 0;
  for (std::string line; std::getline(csv, line);) ++lines;
  EXPECT_EQ(lines, 13);
  EXPECT_TRUE(fs::exists(a / "checkpoints" / "epoch_0006.pt"));
  EXPECT_TRUE(fs::exists(a / "last.pt"));
  // A second run into the same folder without --resume is refused.
  auto again = Trainer::Create(MakeModel(11), FastOptions(6), SmallPreprocess(), set, a).value()->Run(false);
  EXPECT_EQ(again.status().code(), util::StatusCode::kAlreadyExists);
  fs::remove_all(a);
  fs::remove_all(b);
}

TEST(TrainerTest, ResumeContinuesIdentically) {
  const TrainingSet set = SmallSet(4);
  const fs::path full = FreshDir("full"), part = FreshDir("part");
  const std::vector<StepRecord> straight = RunTraining(set, full, 3, false);
  ASSERT_EQ(straight.size(), 6u);
  {
    // The same 3-epoch run, stopped after epoch 2 ...
    auto trainer = Trainer::Create(MakeModel(11), FastOptions(3), SmallPreprocess(), set, part).value();
    TrainerCallbacks cb;
    int epochs_done = 0;
    cb.on_epoch = [&](const EpochRecord&) { ++epochs_done; };
    cb.stop_requested = [&] { return epochs_done == 2; };
    auto summary = trainer->Run(false, cb);
    ASSERT_TRUE(summary.ok()) << summary.status().ToString();
    EXPECT_EQ(summary.value().epochs.size(), 2u);
  }
  // ... and resumed by a fresh process state (another initialisation seed: the checkpoint wins).
  const std::vector<StepRecord> resumed = RunTraining(set, part, 3, true, /*init_seed=*/999);
  ASSERT_EQ(resumed.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(resumed[i].step, straight[4 + i].step);
    EXPECT_EQ(resumed[i].lr, straight[4 + i].lr);
    EXPECT_EQ(resumed[i].total, straight[4 + i].total) << "step " << resumed[i].step;
  }
  // The final weights are identical.
  TrainableModel a = MakeModel(1), b = MakeModel(2);
  ASSERT_TRUE(a.load((full / "last.pt").string()).ok());
  ASSERT_TRUE(b.load((part / "last.pt").string()).ok());
  const auto pa = a.module->named_parameters(), pb = b.module->named_parameters();
  ASSERT_EQ(pa.size(), pb.size());
  for (const auto& item : pa) EXPECT_TRUE(torch::equal(item.value(), pb[item.key()])) << item.key();
  // steps.csv has each step once.
  std::ifstream csv(part / "steps.csv");
  int lines = 0;
  for (std::string line; std::getline(csv, line);) ++lines;
  EXPECT_EQ(lines, 7);
  fs::remove_all(full);
  fs::remove_all(part);
}

// train.precision bf16: the same run under bfloat16 autocast. Its losses differ from float32's
// (the autocast is on) by the size of bfloat16's rounding, and it learns as well.
TEST(TrainerTest, Bf16PrecisionTrainsUnderAutocast) {
  if (const std::string why = Bf16Unavailable(); !why.empty()) GTEST_SKIP() << why;
  const TrainingSet set = SmallSet(4);
  const fs::path a = FreshDir("fp32"), b = FreshDir("bf16");
  const std::vector<StepRecord> fp32 = RunTraining(set, a, 6, false);
  const std::vector<StepRecord> bf16 = RunTraining(set, b, 6, false, 11, pipeline::TrainPrecision::kBf16);
  ASSERT_EQ(fp32.size(), 12u);
  ASSERT_EQ(bf16.size(), 12u);
  EXPECT_NE(bf16[0].total, fp32[0].total);                           // autocast changed the arithmetic
  EXPECT_NEAR(bf16[0].total, fp32[0].total, 0.02 * fp32[0].total);  // by bfloat16's rounding, no more
  for (const StepRecord& r : bf16) EXPECT_TRUE(std::isfinite(r.total)) << "step " << r.step;
  const double first = (bf16[0].total + bf16[1].total) / 2, last = (bf16[10].total + bf16[11].total) / 2;
  EXPECT_LT(last, 0.8 * first);
  fs::remove_all(a);
  fs::remove_all(b);
}

TEST(TrainerTest, Bf16PrecisionIsRefusedWithoutTheInstructions) {
  ::setenv("POSEVOTE_ASSUME_NO_BF16", "1", 1);
  pipeline::TrainOptions o = FastOptions(1);
  o.precision = pipeline::TrainPrecision::kBf16;
  const TrainingSet set = SmallSet(2);
  auto trainer = Trainer::Create(MakeModel(1), o, SmallPreprocess(), set, FreshDir("nobf16"));
  ::unsetenv("POSEVOTE_ASSUME_NO_BF16");
  ASSERT_FALSE(trainer.ok());
  EXPECT_EQ(trainer.status().code(), util::StatusCode::kFailedPrecondition);
  EXPECT_NE(trainer.status().message().find("train.precision bf16"), std::string::npos) << trainer.status().message();
  EXPECT_NE(trainer.status().message().find("use train.precision: float32"), std::string::npos);
}

TEST(TrainerTest, ResumeWithoutStateIsAnError) {
  const TrainingSet set = SmallSet(2);
  const fs::path dir = FreshDir("none");
  auto r = Trainer::Create(MakeModel(1), FastOptions(1), SmallPreprocess(), set, dir).value()->Run(true);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), util::StatusCode::kNotFound);
  EXPECT_NE(r.status().message().find("trainer_state.json"), std::string::npos);
  fs::remove_all(dir);
}

// Precise BN: the running statistics become the plain average of the per-batch statistics the
// BatchNorm layer saw (recomputed here from the recorded inputs through the layer before it),
// the momentum is restored, and no parameter moves.
TEST(TrainerTest, RecalibrateBatchNormAveragesTheBatchStatistics) {
  const TrainingSet set = SmallSet(5);
  TrainableModel model = MakeModel(3);
  torch::nn::BatchNorm1dImpl* bn = nullptr;
  torch::nn::Conv1dImpl* conv = nullptr;
  for (const auto& item : model.module->named_modules()) {
    if (auto* b = item.value()->as<torch::nn::BatchNorm1dImpl>()) bn = b;
    if (item.key() == "c1") conv = item.value()->as<torch::nn::Conv1dImpl>();
  }
  ASSERT_NE(bn, nullptr);
  ASSERT_NE(conv, nullptr);
  {
    torch::NoGradGuard no_grad;
    bn->running_mean.fill_(5);  // as if training had left them anywhere
    bn->running_var.fill_(7);
  }
  std::vector<at::Tensor> parameters;
  for (const at::Tensor& p : model.module->parameters()) parameters.push_back(p.detach().clone());
  std::vector<at::Tensor> clouds;
  const auto forward = model.forward;
  model.forward = [&clouds, forward](const NetworkInput& in) {
    clouds.push_back(in.cloud.clone());
    return forward(in);
  };
  const util::Status st = RecalibrateBatchNorm(model, set, SmallPreprocess(), 3, 2, 9);
  ASSERT_TRUE(st.ok()) << st.ToString();
  ASSERT_EQ(clouds.size(), 3u);

  torch::NoGradGuard no_grad;
  at::Tensor mean_sum = torch::zeros({32}), var_sum = torch::zeros({32});
  for (const at::Tensor& cloud : clouds) {
    EXPECT_EQ(cloud.size(0), 2);
    at::Tensor x = cloud.clone();
    x.narrow(1, 3, 3).div_(255.0);
    const at::Tensor flat = conv->forward(x).transpose(0, 1).reshape({32, -1});  // channel × (B·N)
    mean_sum += flat.mean(1);
    var_sum += flat.var(1, /*unbiased=*/true);
  }
  EXPECT_TRUE(torch::allclose(bn->running_mean, mean_sum / 3, 1e-4, 1e-5)) << bn->running_mean - mean_sum / 3;
  EXPECT_TRUE(torch::allclose(bn->running_var, var_sum / 3, 1e-4, 1e-5)) << bn->running_var - var_sum / 3;
  EXPECT_EQ(bn->num_batches_tracked.item<std::int64_t>(), 3);
  ASSERT_TRUE(bn->options.momentum().has_value());
  EXPECT_DOUBLE_EQ(*bn->options.momentum(), 0.1);
  EXPECT_TRUE(model.module->is_training());
  const std::vector<at::Tensor> after = model.module->parameters();
  ASSERT_EQ(after.size(), parameters.size());
  for (std::size_t i = 0; i < after.size(); ++i) EXPECT_TRUE(torch::equal(after[i], parameters[i])) << i;
}

TEST(TrainerTest, RecalibrateBatchNormRejectsNoBatches) {
  const TrainingSet set = SmallSet(1);
  const util::Status st = RecalibrateBatchNorm(MakeModel(1), set, SmallPreprocess(), 0, 2, 1);
  EXPECT_EQ(st.code(), util::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("batches >= 1"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace posevote::nn
