#include "posevote/geometry/pyramid.h"

#include <algorithm>
#include <cstdint>
#include <iterator>
#include <limits>
#include <opencv2/core.hpp>
#include <string>
#include <utility>

#include "posevote/geometry/kdtree.h"
#include "posevote/util/check.h"
#include "posevote/util/parallel_for.h"

namespace posevote::geometry {

namespace {

// Queries per work chunk: large enough to amortise the hand-out, small enough to balance.
constexpr int kQueryChunk = 512;

// Search results while they are written: one contiguous row per query.
using IndexRows = Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Spreads the low 10 bits of x to every third bit (for a 30-bit Morton code).
inline std::uint32_t SpreadBits(std::uint32_t x) {
  x &= 0x3ffu;
  x = (x | (x << 16)) & 0x30000ffu;
  x = (x | (x << 8)) & 0x300f00fu;
  x = (x | (x << 4)) & 0x30c30c3u;
  x = (x | (x << 2)) & 0x9249249u;
  return x;
}

// The query rows in Morton (Z-curve) order of their coordinates on a 1024³ grid over their
// bounding box. Consecutive queries then walk nearby parts of the tree; on shuffled samples this
// makes the 16-NN search about 25 % faster than the input order. Ties keep the input order.
std::vector<int> SpatialOrder(const Eigen::Ref<const Points3f>& queries) {
  const auto n = static_cast<std::size_t>(queries.rows());
  std::vector<int> order(n);
  if (n == 0) return order;
  const Eigen::RowVector3f low = queries.colwise().minCoeff();
  const Eigen::RowVector3f high = queries.colwise().maxCoeff();
  std::vector<std::uint64_t> keys(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint32_t code = 0;
    for (int d = 0; d < 3; ++d) {
      const float extent = high[d] - low[d];
      const float cell = extent > 0 ? (queries(static_cast<Eigen::Index>(i), d) - low[d]) / extent * 1023.0f : 0.0f;
      const auto q = static_cast<std::uint32_t>(cell >= 0 ? std::min(cell, 1023.0f) : 0.0f);  // NaN → 0
      code |= SpreadBits(q) << d;
    }
    keys[i] = (static_cast<std::uint64_t>(code) << 32) | i;
  }
  std::sort(keys.begin(), keys.end());
  for (std::size_t i = 0; i < n; ++i) order[i] = static_cast<int>(keys[i] & 0xffffffffu);
  return order;
}

// The points of a KnnIndex, which needs at least one.
Points3f KnnIndexPoints(Points3f points) {
  PV_CHECK_MSG(points.rows() > 0, "a kNN index needs at least one point");
  return points;
}

}  // namespace

KnnIndex::KnnIndex(Points3f points, int leaf_size) : tree_(KnnIndexPoints(std::move(points)), leaf_size) {}

int KnnIndex::size() const { return tree_.size(); }
const Points3f& KnnIndex::points() const { return tree_.points(); }

void KnnIndex::SearchChunk(const Eigen::Ref<const Points3f>& queries, int k, const int* order, int begin, int end,
                           int* out) const {
  std::vector<float> distances(static_cast<std::size_t>(k));
  for (int t = begin; t < end; ++t) {
    const int q = order == nullptr ? t : order[t];
    tree_.KNearest(queries.row(q).data(), k, out + static_cast<std::ptrdiff_t>(q) * k, distances.data());
  }
}

void KnnIndex::NearestChunk(const Eigen::Ref<const Points3f>& queries, const int* order, int begin, int end,
                            int* out) const {
  int previous = -1;  // the query answered last
  for (int t = begin; t < end; ++t) {
    const int q = order == nullptr ? t : order[t];
    const float* query = queries.row(q).data();
    if (previous >= 0 && query[0] == queries(previous, 0) && query[1] == queries(previous, 1) &&
        query[2] == queries(previous, 2)) {
      out[q] = out[previous];
    } else {
      out[q] = tree_.Nearest(query, nullptr, previous >= 0 ? out[previous] : -1);
    }
    previous = q;
  }
}

Eigen::MatrixXi KnnIndex::Search(const Eigen::Ref<const Points3f>& queries, int k, int num_threads) const {
  return Search(queries, k, SpatialOrder(queries), num_threads);
}

Eigen::MatrixXi KnnIndex::Search(const Eigen::Ref<const Points3f>& queries, int k, const std::vector<int>& order,
                                 int num_threads) const {
  PV_CHECK_MSG(k >= 1 && k <= size(), "k = " << k << " for an index of " << size() << " points");
  PV_CHECK(order.size() == static_cast<std::size_t>(queries.rows()));
  const int num_queries = static_cast<int>(queries.rows());
  IndexRows found(num_queries, k);
  util::ParallelFor(num_queries, kQueryChunk, num_threads,
                        [&](int begin, int end) { SearchChunk(queries, k, order.data(), begin, end, found.data()); });
  return found;
}

Eigen::VectorXi KnnIndex::Nearest(const Eigen::Ref<const Points3f>& queries, int num_threads) const {
  return Nearest(queries, {}, num_threads);
}

Eigen::VectorXi KnnIndex::Nearest(const Eigen::Ref<const Points3f>& queries, const std::vector<int>& order,
                                  int num_threads) const {
  PV_CHECK(order.empty() || order.size() == static_cast<std::size_t>(queries.rows()));
  const int num_queries = static_cast<int>(queries.rows());
  Eigen::VectorXi out(num_queries);
  const int* order_data = order.empty() ? nullptr : order.data();
  util::ParallelFor(num_queries, kQueryChunk, num_threads,
                        [&](int begin, int end) { NearestChunk(queries, order_data, begin, end, out.data()); });
  return out;
}

namespace {

util::Status ValidateOptions(const PyramidOptions& o, int num_points) {
  if (o.num_levels < 0) return util::InvalidArgument("num_levels must be >= 0");
  if (o.num_neighbours < 1) return util::InvalidArgument("num_neighbours must be >= 1");
  if (o.sub_sampling_ratio < 1) return util::InvalidArgument("sub_sampling_ratio must be >= 1");
  if (o.leaf_size < 1) return util::InvalidArgument("leaf_size must be >= 1");
  int n = num_points;
  for (int l = 0; l < o.num_levels; ++l) {
    if (n < o.num_neighbours) {
      return util::InvalidArgument("pyramid level " + std::to_string(l) + " has " + std::to_string(n) +
                                   " points, fewer than num_neighbours = " + std::to_string(o.num_neighbours));
    }
    n /= o.sub_sampling_ratio;
  }
  if (o.num_levels > 0 && n < 1) {
    return util::InvalidArgument("pyramid level " + std::to_string(o.num_levels) + " would have no point (" +
                                 std::to_string(num_points) + " points, ratio " + std::to_string(o.sub_sampling_ratio) +
                                 ")");
  }
  if (!o.fusion_indices) return util::Status::Ok();
  if (static_cast<int>(o.encoder_strides.size()) != o.num_levels) {
    return util::InvalidArgument("encoder_strides needs one stride per level (" + std::to_string(o.num_levels) +
                                 "), got " + std::to_string(o.encoder_strides.size()));
  }
  if (static_cast<int>(o.decoder_strides.size()) > std::max(0, o.num_levels - 1)) {
    return util::InvalidArgument(
        "decoder_strides may have at most num_levels - 1 = " + std::to_string(std::max(0, o.num_levels - 1)) +
        " strides, got " + std::to_string(o.decoder_strides.size()));
  }
  for (const std::vector<int>* strides : {&o.encoder_strides, &o.decoder_strides}) {
    for (int s : *strides) {
      if (s < 1) return util::InvalidArgument("fusion strides must be >= 1, got " + std::to_string(s));
    }
  }
  if (o.fusion_neighbours < 1) return util::InvalidArgument("fusion_neighbours must be >= 1");
  return util::Status::Ok();
}

// The pixels (stride·r, stride·c) of the xyz map, r < rows / stride, c < cols / stride, row-major.
Points3f StridedPixels(const cv::Mat& xyz_map, int stride) {
  const int rows = xyz_map.rows / stride;
  const int cols = xyz_map.cols / stride;
  Points3f pixels(static_cast<Eigen::Index>(rows) * cols, 3);
  for (int r = 0; r < rows; ++r) {
    const auto* in = xyz_map.ptr<cv::Vec3f>(r * stride);
    for (int c = 0; c < cols; ++c) {
      const cv::Vec3f& p = in[c * stride];
      pixels.row(static_cast<Eigen::Index>(r) * cols + c) << p[0], p[1], p[2];
    }
  }
  return pixels;
}

}  // namespace

util::Result<PointPyramid> BuildPointPyramid(const Points3f& points, const PyramidOptions& options,
                                             const cv::Mat& xyz_map, int num_threads) {
  const int num_points = static_cast<int>(points.rows());
  PV_RETURN_IF_ERROR(ValidateOptions(options, num_points));
  PointPyramid pyramid;
  if (options.num_levels == 0) return pyramid;
  const bool fusion = options.fusion_indices;
  if (fusion && (xyz_map.empty() || xyz_map.type() != CV_32FC3)) {
    return util::InvalidArgument("fusion indices need the CV_32FC3 xyz map");
  }

  // Level sizes N_0 … N_L; the fusion stages as (name, stride, point level).
  const int num_levels = options.num_levels;
  std::vector<int> sizes(static_cast<std::size_t>(num_levels) + 1);
  sizes[0] = num_points;
  for (int l = 0; l < num_levels; ++l) sizes[l + 1] = sizes[l] / options.sub_sampling_ratio;
  struct Stage {
    std::string name;
    int stride;
    int level;
  };
  std::vector<Stage> stages;
  std::vector<int> strides;  // distinct, one pixel tree each
  if (fusion) {
    for (int l = 0; l < num_levels; ++l)
      stages.push_back({"ds" + std::to_string(l), options.encoder_strides[l], l + 1});
    for (int j = 0; j < static_cast<int>(options.decoder_strides.size()); ++j) {
      stages.push_back({"up" + std::to_string(j), options.decoder_strides[j], num_levels - 1 - j});
    }
    for (const Stage& stage : stages) {
      if (std::find(strides.begin(), strides.end(), stage.stride) != strides.end()) continue;
      const int num_pixels = (xyz_map.rows / stage.stride) * (xyz_map.cols / stage.stride);
      if (num_pixels < options.fusion_neighbours) {
        return util::InvalidArgument(
            "the stride-" + std::to_string(stage.stride) + " pixel map has " + std::to_string(num_pixels) +
            " pixels, fewer than fusion_neighbours = " + std::to_string(options.fusion_neighbours));
      }
      strides.push_back(stage.stride);
    }
  }

  // Phase 1: every tree, one task each (level 0 and the stride-2 pixels dominate).
  std::vector<std::unique_ptr<KnnIndex>> trees(sizes.size() + strides.size());
  util::ParallelFor(static_cast<int>(trees.size()), 1, num_threads, [&](int begin, int end) {
    for (int t = begin; t < end; ++t) {
      Points3f tree_points = t < static_cast<int>(sizes.size()) ? Points3f(points.topRows(sizes[t]))
                                                                : StridedPixels(xyz_map, strides[t - sizes.size()]);
      trees[t] = std::make_unique<KnnIndex>(std::move(tree_points), options.leaf_size);
    }
  });
  auto pixel_tree = [&](int stride) -> const KnnIndex& {
    const auto at = std::find(strides.begin(), strides.end(), stride) - strides.begin();
    return *trees[sizes.size() + static_cast<std::size_t>(at)];
  };

  // One Morton order of all points serves every level: a level's points are a prefix, and the
  // prefix's entries of the order are still spatially coherent.
  const std::vector<int> full_order = SpatialOrder(points);
  std::vector<std::vector<int>> orders(sizes.size());
  for (std::size_t l = 0; l < sizes.size(); ++l) {
    std::copy_if(full_order.begin(), full_order.end(), std::back_inserter(orders[l]),
                 [n = sizes[l]](int i) { return i < n; });
  }

  // Phase 2: all searches as one list of chunks. A batch answers `queries` against `tree` into
  // `out` (k = 0: nearest, seeded, into a vector).
  struct Batch {
    const KnnIndex* tree;
    Eigen::Ref<const Points3f> queries;
    int k;
    const std::vector<int>* order;  // nullptr: row order
    int* out;
  };
  std::vector<IndexRows> neighbour_rows(static_cast<std::size_t>(num_levels));
  std::vector<IndexRows> r2p_rows(stages.size());
  pyramid.levels.resize(static_cast<std::size_t>(num_levels));
  pyramid.fusion.resize(stages.size());
  std::vector<Batch> batches;
  for (int l = 0; l < num_levels; ++l) {
    PointPyramid::Level& level = pyramid.levels[l];
    level.num_points = sizes[l];
    level.upsample.resize(sizes[l]);
    neighbour_rows[l].resize(sizes[l], options.num_neighbours);
    const auto level_points = points.topRows(sizes[l]);
    batches.push_back({trees[l].get(), level_points, options.num_neighbours, &orders[l], neighbour_rows[l].data()});
    batches.push_back({trees[l + 1].get(), level_points, 0, &orders[l], level.upsample.data()});
  }
  for (std::size_t s = 0; s < stages.size(); ++s) {
    PointPyramid::FusionStage& stage = pyramid.fusion[s];
    stage.name = stages[s].name;
    stage.stride = stages[s].stride;
    stage.map_rows = xyz_map.rows / stage.stride;
    stage.map_cols = xyz_map.cols / stage.stride;
    stage.num_points = sizes[stages[s].level];
    const KnnIndex& pixels = pixel_tree(stage.stride);
    stage.pixel_to_point.resize(pixels.size());
    r2p_rows[s].resize(stage.num_points, options.fusion_neighbours);
    const auto stage_points = points.topRows(stage.num_points);
    batches.push_back({&pixels, stage_points, options.fusion_neighbours, &orders[stages[s].level], r2p_rows[s].data()});
    batches.push_back({trees[stages[s].level].get(), pixels.points(), 0, nullptr, stage.pixel_to_point.data()});
  }
  struct Chunk {
    int batch, begin, end;
  };
  std::vector<Chunk> chunks;
  for (std::size_t b = 0; b < batches.size(); ++b) {
    const int n = static_cast<int>(batches[b].queries.rows());
    for (int begin = 0; begin < n; begin += kQueryChunk) {
      chunks.push_back({static_cast<int>(b), begin, std::min(n, begin + kQueryChunk)});
    }
  }
  util::ParallelFor(static_cast<int>(chunks.size()), 1, num_threads, [&](int begin, int end) {
    for (int c = begin; c < end; ++c) {
      const Batch& batch = batches[static_cast<std::size_t>(chunks[c].batch)];
      const int* order = batch.order == nullptr ? nullptr : batch.order->data();
      if (batch.k == 0) {
        batch.tree->NearestChunk(batch.queries, order, chunks[c].begin, chunks[c].end, batch.out);
      } else {
        batch.tree->SearchChunk(batch.queries, batch.k, order, chunks[c].begin, chunks[c].end, batch.out);
      }
    }
  });

  for (int l = 0; l < num_levels; ++l) {
    PointPyramid::Level& level = pyramid.levels[l];
    level.neighbours = neighbour_rows[l];
    level.pool = level.neighbours.topRows(sizes[l + 1]);
  }
  for (std::size_t s = 0; s < stages.size(); ++s) pyramid.fusion[s].point_to_pixels = r2p_rows[s];
  return pyramid;
}

}  // namespace posevote::geometry
