// kNN, the RandLA-Net pyramid and FFB6D's fusion indices against brute force: the brute force
// sorts all points by (squared distance, index) with the distance rounded as the library
// documents, so index sets and orders must match exactly, ties included.
#include "posevote/geometry/pyramid.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <opencv2/core.hpp>
#include <random>
#include <utility>
#include <vector>

#include "posevote/geometry/depth.h"

namespace posevote::geometry {
namespace {

// ((dx² + dy²) + dz²) in float, d = q − p.
float SquaredDistance(const float* q, const float* p) {
  float result = 0.0f;
  for (int d = 0; d < 3; ++d) {
    const float diff = q[d] - p[d];
    result += diff * diff;
  }
  return result;
}

Eigen::MatrixXi BruteForceKnn(const Points3f& points, const Points3f& queries, int k) {
  Eigen::MatrixXi out(queries.rows(), k);
  std::vector<std::pair<float, int>> all(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    for (Eigen::Index i = 0; i < points.rows(); ++i) {
      all[static_cast<std::size_t>(i)] = {SquaredDistance(queries.row(q).data(), points.row(i).data()),
                                          static_cast<int>(i)};
    }
    std::partial_sort(all.begin(), all.begin() + k, all.end());
    for (int j = 0; j < k; ++j) out(q, j) = all[static_cast<std::size_t>(j)].second;
  }
  return out;
}

Points3f RandomPoints(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> xy(-0.3f, 0.3f), z(0.6f, 1.4f);
  Points3f p(n, 3);
  for (int i = 0; i < n; ++i) p.row(i) << xy(rng), xy(rng), z(rng);
  return p;
}

// Points of a lattice with spacing 1/8 (exact in binary), shuffled, some repeated: distances
// tie all the time.
Points3f LatticePoints(unsigned seed) {
  std::vector<Eigen::Vector3f> lattice;
  for (int x = 0; x < 9; ++x) {
    for (int y = 0; y < 9; ++y) {
      for (int z = 0; z < 6; ++z) lattice.emplace_back(x * 0.125f, y * 0.125f, 1.0f + z * 0.125f);
    }
  }
  std::mt19937 rng(seed);
  std::shuffle(lattice.begin(), lattice.end(), rng);
  for (int i = 0; i < 40; ++i) lattice.push_back(lattice[static_cast<std::size_t>(i * 7)]);
  Points3f p(static_cast<Eigen::Index>(lattice.size()), 3);
  for (std::size_t i = 0; i < lattice.size(); ++i) p.row(static_cast<Eigen::Index>(i)) = lattice[i].transpose();
  return p;
}

TEST(KnnIndex, SearchMatchesBruteForce) {
  const Points3f points = RandomPoints(3000, 1);
  const Points3f queries = RandomPoints(500, 2);
  for (int k : {1, 5, 16}) {
    const Eigen::MatrixXi expected = BruteForceKnn(points, queries, k);
    for (int leaf : {1, 10, 16, 64}) {
      const KnnIndex index(points, leaf);
      for (int threads : {1, 2, 3}) {
        ASSERT_EQ(index.Search(queries, k, threads), expected)
            << "k " << k << " leaf " << leaf << " threads " << threads;
      }
    }
  }
}

TEST(KnnIndex, TiesAreBrokenBySmallerIndex) {
  const Points3f points = LatticePoints(3);
  Points3f queries(3 * 60, 3);
  for (int i = 0; i < 60; ++i) {
    const Eigen::RowVector3f p = points.row(i * 5);
    queries.row(3 * i) = p;                                                   // on a (maybe repeated) point
    queries.row(3 * i + 1) = p + Eigen::RowVector3f(0.0625f, 0.0625f, 0.0f);  // a cell's face centre
    queries.row(3 * i + 2) = p + Eigen::RowVector3f(0.0625f, 0.0625f, 0.0625f);
  }
  for (int k : {1, 8, 16, 27}) {
    const Eigen::MatrixXi expected = BruteForceKnn(points, queries, k);
    for (int leaf : {1, 4, 16}) {
      ASSERT_EQ(KnnIndex(points, leaf).Search(queries, k, 2), expected) << "k " << k << " leaf " << leaf;
    }
  }
}

// Runs of close and of identical queries (what Nearest seeds and reuses), and isolated ones.
TEST(KnnIndex, NearestMatchesBruteForce) {
  const Points3f points = RandomPoints(2000, 4);
  Points3f queries(3000, 3);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> jitter(-0.002f, 0.002f);
  for (int i = 0; i < 3000; ++i) {
    if (i % 500 < 100) {
      queries.row(i).setZero();  // invalid pixels
    } else if (i % 3 == 0) {
      queries.row(i) = RandomPoints(1, static_cast<unsigned>(100 + i));
    } else {
      queries.row(i) = queries.row(i - 1) + Eigen::RowVector3f(jitter(rng), jitter(rng), jitter(rng));
    }
  }
  const Eigen::MatrixXi expected = BruteForceKnn(points, queries, 1);
  const KnnIndex index(points, 16);
  for (int threads : {1, 2}) {
    const Eigen::VectorXi got = index.Nearest(queries, threads);
    ASSERT_EQ(got, expected.col(0)) << "threads " << threads;
  }
  const Points3f lattice = LatticePoints(6);
  const Points3f on_lattice = lattice.topRows(100);
  ASSERT_EQ(KnnIndex(lattice, 4).Nearest(on_lattice, 2), BruteForceKnn(lattice, on_lattice, 1).col(0));
  // Cell centres: eight corners at exactly the same distance (dyadic coordinates), the smallest
  // row wins.
  const Points3f centres = on_lattice.rowwise() + Eigen::RowVector3f(0.0625f, 0.0625f, 0.0625f);
  ASSERT_EQ(KnnIndex(lattice, 4).Nearest(centres, 2), BruteForceKnn(lattice, centres, 1).col(0));
}

TEST(KnnIndex, QueryOrderDoesNotChangeResults) {
  const Points3f points = LatticePoints(14);
  const Points3f queries = RandomPoints(700, 15) * 0.5f;
  std::vector<int> order(700);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), std::mt19937(16));
  const KnnIndex index(points, 8);
  EXPECT_EQ(index.Search(queries, 16, order, 2), BruteForceKnn(points, queries, 16));
  EXPECT_EQ(index.Nearest(queries, order, 2), BruteForceKnn(points, queries, 1).col(0));
}

TEST(KnnIndex, KEqualsTheNumberOfPoints) {
  const Points3f points = RandomPoints(20, 7);
  const KnnIndex index(points, 3);
  EXPECT_EQ(index.size(), 20);
  EXPECT_EQ(index.Search(points, 20, 1), BruteForceKnn(points, points, 20));
}

// The reference sizes: 12 800 points → levels of 12 800, 3200, 800, 200 points, pooling rows of
// 3200, 800, 200, 50.
TEST(PointPyramid, SizesPerLevel) {
  const Points3f points = RandomPoints(12800, 8);
  auto pyramid = BuildPointPyramid(points, {}, cv::Mat(), 2);
  ASSERT_TRUE(pyramid.ok()) << pyramid.status().ToString();
  const std::vector<int> sizes = {12800, 3200, 800, 200, 50};
  ASSERT_EQ(pyramid->levels.size(), 4u);
  for (int l = 0; l < 4; ++l) {
    const PointPyramid::Level& level = pyramid->levels[l];
    EXPECT_EQ(level.num_points, sizes[l]);
    EXPECT_EQ(level.neighbours.rows(), sizes[l]);
    EXPECT_EQ(level.neighbours.cols(), 16);
    EXPECT_EQ(level.pool.rows(), sizes[l + 1]);
    EXPECT_EQ(level.pool.cols(), 16);
    EXPECT_EQ(level.upsample.size(), sizes[l]);
    EXPECT_GE(level.neighbours.minCoeff(), 0);
    EXPECT_LT(level.neighbours.maxCoeff(), sizes[l]);
    EXPECT_LT(level.upsample.maxCoeff(), sizes[l + 1]);
  }
  EXPECT_TRUE(pyramid->fusion.empty());
}

// Sampled points with wrap-padding duplicates (3000 distinct points repeated up to 4096).
Points3f PaddedPoints() {
  const Points3f distinct = RandomPoints(3000, 9);
  Points3f points(4096, 3);
  for (int i = 0; i < 4096; ++i) points.row(i) = distinct.row(i % 3000);
  std::vector<int> order(4096);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), std::mt19937(10));
  Points3f shuffled(4096, 3);
  for (int i = 0; i < 4096; ++i) shuffled.row(i) = points.row(order[static_cast<std::size_t>(i)]);
  return shuffled;
}

TEST(PointPyramid, IndicesMatchBruteForce) {
  const Points3f points = PaddedPoints();
  auto pyramid = BuildPointPyramid(points, {}, cv::Mat(), 2);
  ASSERT_TRUE(pyramid.ok()) << pyramid.status().ToString();
  int n = 4096;
  for (const PointPyramid::Level& level : pyramid->levels) {
    const Points3f level_points = points.topRows(n);
    const Points3f sub_points = points.topRows(n / 4);
    const Eigen::MatrixXi neighbours = BruteForceKnn(level_points, level_points, 16);
    ASSERT_EQ(level.neighbours, neighbours) << "level of " << n;
    ASSERT_EQ(level.pool, neighbours.topRows(n / 4)) << "level of " << n;
    ASSERT_EQ(level.upsample, BruteForceKnn(sub_points, level_points, 1).col(0)) << "level of " << n;
    n /= 4;
  }
}

TEST(PointPyramid, IsDeterministic) {
  const Points3f points = RandomPoints(5000, 11);
  PyramidOptions small_leaves;
  small_leaves.leaf_size = 4;
  const PointPyramid a = BuildPointPyramid(points, {}, cv::Mat(), 1).value();
  const PointPyramid b = BuildPointPyramid(points, {}, cv::Mat(), 2).value();
  const PointPyramid c = BuildPointPyramid(points, small_leaves, cv::Mat(), 2).value();
  ASSERT_EQ(a.levels.size(), 4u);
  for (std::size_t l = 0; l < a.levels.size(); ++l) {
    for (const PointPyramid* other : {&b, &c}) {
      EXPECT_EQ(a.levels[l].neighbours, other->levels[l].neighbours);
      EXPECT_EQ(a.levels[l].pool, other->levels[l].pool);
      EXPECT_EQ(a.levels[l].upsample, other->levels[l].upsample);
    }
  }
}

TEST(PointPyramid, RejectsWhatCannotBeBuilt) {
  const Points3f points = RandomPoints(500, 12);  // levels of 500, 125, 31, 7 points
  auto too_small = BuildPointPyramid(points, {});
  EXPECT_EQ(too_small.status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_NE(too_small.status().message().find("level 3 has 7 points"), std::string::npos)
      << too_small.status().message();
  PyramidOptions three;
  three.num_levels = 3;
  EXPECT_TRUE(BuildPointPyramid(points, three).ok());
  PyramidOptions none;
  none.num_levels = 0;
  auto empty = BuildPointPyramid(points, none);
  ASSERT_TRUE(empty.ok());
  EXPECT_TRUE(empty->levels.empty());

  PyramidOptions fusion = three;
  fusion.fusion_indices = true;
  EXPECT_EQ(BuildPointPyramid(points, fusion).status().code(), util::StatusCode::kInvalidArgument);  // strides
  fusion.encoder_strides = {4, 8, 8};
  fusion.decoder_strides = {4, 2};
  EXPECT_EQ(BuildPointPyramid(points, fusion).status().code(), util::StatusCode::kInvalidArgument);  // no map
  const cv::Mat tiny_map(12, 12, CV_32FC3, cv::Scalar::all(0.5));
  EXPECT_EQ(BuildPointPyramid(points, fusion, tiny_map).status().code(),
            util::StatusCode::kInvalidArgument);  // 3×3 pixels at stride 4, fewer than 16
}

// A 48×64 frame: a tilted plane with a bump and a block of invalid pixels (xyz = 0, kept in the
// strided maps as the reference does); 1024 sampled points → levels 1024, 256, 64, 16 (+ 4).
struct SmallFrame {
  CameraIntrinsics camera{60.0, 60.0, 31.5, 23.5, 64, 48};
  cv::Mat xyz;
  Points3f points;
  SmallFrame() {
    cv::Mat depth(48, 64, CV_32F);
    for (int v = 0; v < 48; ++v) {
      for (int u = 0; u < 64; ++u) {
        const float bump = std::exp(-((u - 40) * (u - 40) + (v - 20) * (v - 20)) / 50.0f);
        depth.at<float>(v, u) = 0.8f + 0.004f * v - 0.1f * bump;
      }
    }
    depth(cv::Rect(5, 30, 12, 10)).setTo(0);
    xyz = BackProject(depth, camera).value();
    const std::vector<int> pixels = SampleValidPixels(depth, 1024, 13).value();
    points.resize(1024, 3);
    for (int i = 0; i < 1024; ++i) {
      const cv::Vec3f& p = xyz.at<cv::Vec3f>(pixels[i] / 64, pixels[i] % 64);
      points.row(i) << p[0], p[1], p[2];
    }
  }
  Points3f Pixels(int stride) const {
    Points3f out((48 / stride) * (64 / stride), 3);
    for (int r = 0; r < 48 / stride; ++r) {
      for (int c = 0; c < 64 / stride; ++c) {
        const cv::Vec3f& p = xyz.at<cv::Vec3f>(r * stride, c * stride);
        out.row(r * (64 / stride) + c) << p[0], p[1], p[2];
      }
    }
    return out;
  }
};

TEST(FusionIndices, MatchBruteForce) {
  const SmallFrame frame;
  PyramidOptions options;
  options.fusion_indices = true;
  auto pyramid = BuildPointPyramid(frame.points, options, frame.xyz, 2);
  ASSERT_TRUE(pyramid.ok()) << pyramid.status().ToString();
  struct Expected {
    const char* name;
    int stride;
    int num_points;
  };
  const std::vector<Expected> stages = {{"ds0", 4, 256}, {"ds1", 8, 64}, {"ds2", 8, 16}, {"ds3", 8, 4},
                                        {"up0", 4, 16},  {"up1", 2, 64}, {"up2", 2, 256}};
  ASSERT_EQ(pyramid->fusion.size(), stages.size());
  for (std::size_t s = 0; s < stages.size(); ++s) {
    const PointPyramid::FusionStage& stage = pyramid->fusion[s];
    EXPECT_EQ(stage.name, stages[s].name);
    EXPECT_EQ(stage.stride, stages[s].stride);
    EXPECT_EQ(stage.num_points, stages[s].num_points);
    EXPECT_EQ(stage.map_rows, 48 / stage.stride);
    EXPECT_EQ(stage.map_cols, 64 / stage.stride);
    const Points3f pixels = frame.Pixels(stage.stride);
    const Points3f stage_points = frame.points.topRows(stage.num_points);
    ASSERT_EQ(stage.point_to_pixels, BruteForceKnn(pixels, stage_points, 16)) << stage.name;
    ASSERT_EQ(stage.pixel_to_point, BruteForceKnn(stage_points, pixels, 1).col(0)) << stage.name;
  }
}

}  // namespace
}  // namespace posevote::geometry
