// One composed Pipeline used from several threads at once, on different synthetic frames, must
// give the results of sequential runs bit for bit (Pipeline::Run is const and re-entrant; see
// docs/reliability.md for which objects are thread-safe). Two compositions of configs/oracle.yaml:
// oracle + wvwv + kabsch as written, and oracle + meanshift + kabsch + refiner/ceres.
//
// Under ThreadSanitizer (docs/reliability.md) MeanShift runs with threads: 1: libgomp is not
// built with TSan, so its barriers are invisible to TSan and every OpenMP region would be
// reported as a race; with one thread no OpenMP team is started.
#include <gtest/gtest.h>

#include <atomic>
#include <cstring>
#include <new>
#include <string>
#include <thread>
#include <vector>

#include "posevote/pipeline/config.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/synth/scene.h"
#include "posevote/util/parallel_for.h"

#if defined(__SANITIZE_THREAD__)
#define POSEVOTE_UNDER_TSAN 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define POSEVOTE_UNDER_TSAN 1
#endif
#endif

namespace posevote::pipeline {
namespace {

constexpr int kThreads = 4;
constexpr int kFrames = 8;

#ifdef POSEVOTE_UNDER_TSAN
constexpr bool kUnderTsan = true;
#else
constexpr bool kUnderTsan = false;
#endif

// Exact equality of doubles/floats, bit for bit (NaN == NaN with the same payload).
template <typename Derived>
bool SameBits(const Eigen::DenseBase<Derived>& a, const Eigen::DenseBase<Derived>& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return false;
  const auto ea = a.derived().eval(), eb = b.derived().eval();
  return std::memcmp(ea.data(), eb.data(), sizeof(typename Derived::Scalar) * static_cast<std::size_t>(ea.size())) == 0;
}

// Everything of a FrameResult except the timings, compared bit for bit.
void ExpectSameResult(const FrameResult& a, const FrameResult& b, const std::string& what) {
  SCOPED_TRACE(what);
  ASSERT_EQ(a.poses.size(), b.poses.size());
  for (std::size_t i = 0; i < a.poses.size(); ++i) {
    const PoseEstimate& pa = a.poses[i];
    const PoseEstimate& pb = b.poses[i];
    EXPECT_EQ(pa.obj_id, pb.obj_id);
    EXPECT_EQ(pa.status.code(), pb.status.code());
    EXPECT_EQ(pa.status.message(), pb.status.message());
    EXPECT_TRUE(SameBits(pa.cam_from_obj.rotation, pb.cam_from_obj.rotation)) << "object " << pa.obj_id;
    EXPECT_TRUE(SameBits(pa.cam_from_obj.translation, pb.cam_from_obj.translation)) << "object " << pa.obj_id;
    EXPECT_EQ(std::memcmp(&pa.score, &pb.score, sizeof(double)), 0);
    EXPECT_TRUE(SameBits(pa.keypoints.positions, pb.keypoints.positions)) << "object " << pa.obj_id;
    EXPECT_EQ(pa.keypoints.inlier_counts, pb.keypoints.inlier_counts);
    EXPECT_EQ(pa.keypoints.spread_m, pb.keypoints.spread_m);
  }
  EXPECT_EQ(a.prediction.labels, b.prediction.labels);
  ASSERT_EQ(a.prediction.offsets.size(), b.prediction.offsets.size());
  for (std::size_t f = 0; f < a.prediction.offsets.size(); ++f) {
    EXPECT_TRUE(SameBits(a.prediction.offsets[f], b.prediction.offsets[f])) << "field " << f;
  }
}

class ConcurrencyTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto objects = synth::MakeSyntheticObjects(3);
    ASSERT_TRUE(objects.ok()) << objects.status().ToString();
    objects_ = new ObjectSet(std::move(objects).value());
    synth::SyntheticSceneOptions scene;
    scene.width = 320;
    scene.height = 240;
    scene.fx = scene.fy = 533.0;
    scene.cx = 160.0;
    scene.cy = 120.0;
    frames_ = new std::vector<Frame>();
    for (int f = 0; f < kFrames; ++f) {
      auto frame = synth::RenderSyntheticFrame(*objects_, scene, 100 + static_cast<std::uint64_t>(f));
      ASSERT_TRUE(frame.ok()) << frame.status().ToString();
      frames_->push_back(std::move(frame).value());
    }
  }
  static void TearDownTestSuite() {
    delete objects_;
    delete frames_;
  }

  // configs/oracle.yaml with `overrides`, composed with the build tree's plugins.
  std::unique_ptr<Pipeline> Compose(std::vector<std::string> overrides) {
    overrides.push_back("preprocess.num_points=3000");
    util::Diagnostics diagnostics;
    auto loaded = LoadPipelineConfig(std::string(POSEVOTE_SOURCE_DIR) + "/configs/oracle.yaml", overrides, loader_,
                                     registry_, diagnostics);
    EXPECT_TRUE(loaded.has_value()) << diagnostics.ToString();
    if (!loaded) return nullptr;
    auto pipeline = Pipeline::Compose(loaded->options, registry_, diagnostics);
    EXPECT_NE(pipeline, nullptr) << diagnostics.ToString();
    return pipeline;
  }

  // Sequential results, then kThreads threads sharing `pipeline`, each running every frame in
  // its own order (so that different frames are in flight at the same time), twice.
  void ExpectThreadsMatchSequential(const Pipeline& pipeline) {
    std::vector<FrameResult> sequential;
    for (const Frame& frame : *frames_) {
      auto result = pipeline.Run(frame, *objects_);
      ASSERT_TRUE(result.ok()) << result.status().ToString();
      ASSERT_FALSE(result->poses.empty());
      sequential.push_back(std::move(result).value());
    }
    constexpr int kRounds = 2;
    std::vector<std::vector<std::optional<FrameResult>>> threaded(
        kThreads, std::vector<std::optional<FrameResult>>(kFrames * kRounds));
    std::vector<std::string> failures(kThreads);
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        for (int i = 0; i < kFrames * kRounds; ++i) {
          const int f = (i + 3 * t) % kFrames;
          auto result = pipeline.Run((*frames_)[static_cast<std::size_t>(f)], *objects_);
          if (!result.ok()) {
            failures[static_cast<std::size_t>(t)] = result.status().ToString();
            return;
          }
          threaded[static_cast<std::size_t>(t)][static_cast<std::size_t>(i)] = std::move(result).value();
        }
      });
    }
    for (std::thread& thread : threads) thread.join();
    for (int t = 0; t < kThreads; ++t) {
      ASSERT_TRUE(failures[static_cast<std::size_t>(t)].empty()) << failures[static_cast<std::size_t>(t)];
      for (int i = 0; i < kFrames * kRounds; ++i) {
        const int f = (i + 3 * t) % kFrames;
        const auto& result = threaded[static_cast<std::size_t>(t)][static_cast<std::size_t>(i)];
        ASSERT_TRUE(result.has_value());
        ExpectSameResult(sequential[static_cast<std::size_t>(f)], *result,
                         "thread " + std::to_string(t) + ", frame " + std::to_string(f));
      }
    }
  }

  plugin::Loader loader_;
  plugin::Registry registry_;
  static ObjectSet* objects_;
  static std::vector<Frame>* frames_;
};

ObjectSet* ConcurrencyTest::objects_ = nullptr;
std::vector<Frame>* ConcurrencyTest::frames_ = nullptr;

// util::ParallelFor: every index in exactly one chunk, chunks at most `chunk` long, whatever
// the thread count; an exception thrown on any thread comes back to the caller after the join.
TEST(ParallelForTest, EveryIndexOnceAndExceptionsComeBackToTheCaller) {
  for (const int threads : {1, 2, 4, 9}) {
    for (const int n : {0, 1, 7, 1000}) {
      std::vector<std::atomic<int>> hits(static_cast<std::size_t>(n));
      std::atomic<int> too_long{0};
      util::ParallelFor(n, 16, threads, [&](int begin, int end) {
        if (end - begin > 16 && threads > 1) ++too_long;
        for (int i = begin; i < end; ++i) ++hits[static_cast<std::size_t>(i)];
      });
      EXPECT_EQ(too_long.load(), 0);
      for (int i = 0; i < n; ++i) ASSERT_EQ(hits[static_cast<std::size_t>(i)].load(), 1) << "n " << n << " index " << i;
    }
  }
  std::atomic<int> chunks{0};
  EXPECT_THROW(util::ParallelFor(1000, 10, 4,
                                 [&](int begin, int) {
                                   ++chunks;
                                   if (begin == 500) throw std::bad_alloc();
                                 }),
               std::bad_alloc);
  EXPECT_LE(chunks.load(), 100);
}

TEST_F(ConcurrencyTest, OracleWvwvKabsch) {
  const auto pipeline = Compose({});
  ASSERT_NE(pipeline, nullptr);
  EXPECT_EQ(pipeline->voter().key(), "voter/wvwv");
  ExpectThreadsMatchSequential(*pipeline);
}

TEST_F(ConcurrencyTest, OracleMeanShiftKabschCeres) {
  std::vector<std::string> overrides = {"voter={type: voter/meanshift}", "refiner.type=refiner/ceres"};
  if (kUnderTsan) overrides.push_back("voter.params.threads=1");
  const auto pipeline = Compose(overrides);
  ASSERT_NE(pipeline, nullptr);
  EXPECT_EQ(pipeline->voter().key(), "voter/meanshift");
  ASSERT_NE(pipeline->refiner(), nullptr);
  ExpectThreadsMatchSequential(*pipeline);
}

}  // namespace
}  // namespace posevote::pipeline
