// Neighbour indices for the point backbone: exact kNN over 3-D points (batched and threaded over
// geometry::KdTree, kdtree.h), the [RandLA-Net] level pyramid that [FFB6D] and [DFTr]
// feed it (docs/references.md §1.1, §6 item 8), and [FFB6D]'s bidirectional fusion indices between point
// levels and strided pixel maps (docs/references.md §3.7).
//
// Index conventions: every point set is a prefix of the sampled points (Observation::points):
// level l holds points [0, N_l). Indices into a level or a stage's point set are therefore rows
// of the sampled points. Indices into a strided pixel map are flat, row·map_cols + column.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "posevote/geometry/kdtree.h"
#include "posevote/geometry/types.h"
#include "posevote/util/status.h"

namespace posevote::geometry {

struct PyramidOptions;
struct PointPyramid;

// Exact k-nearest-neighbour queries over a fixed 3-D point set, many at a time: KdTree<float>'s
// queries (kdtree.h: squared Euclidean distances in float, ties to the smaller point index) run
// in batches on several threads. Results are therefore a function of the inputs alone: they do
// not depend on the tree's layout, the leaf size or the thread count.
// Thread-safety: the const queries may run concurrently. Memory: the index copies the points.
class KnnIndex {
 public:
  // Builds the kd-tree over `points` (M × 3, metres; at least one point). O(M log M).
  explicit KnnIndex(Points3f points, int leaf_size = 16);

  int size() const;
  const Points3f& points() const;

  // For each query row, the indices of its k nearest points, nearest first: Q × k.
  // PV_CHECKs 1 ≤ k ≤ size(). The queries run in Morton order of their coordinates (for
  // locality), handed out in chunks of 512 to num_threads threads (std::thread, the caller
  // included). O(Q · (log Q + log M + k)) expected.
  Eigen::MatrixXi Search(const Eigen::Ref<const Points3f>& queries, int k, int num_threads = 1) const;
  // The same, running the queries in `order` (a permutation of the query rows), for callers that
  // have a spatially coherent order already.
  Eigen::MatrixXi Search(const Eigen::Ref<const Points3f>& queries, int k, const std::vector<int>& order,
                         int num_threads) const;

  // k = 1, as a vector of Q indices. Each query's search is seeded with the previous query's
  // answer (within a chunk), and a query equal to the previous one reuses it, so runs of nearby
  // or identical queries (the pixels of a row, invalid pixels at the origin) are cheap.
  Eigen::VectorXi Nearest(const Eigen::Ref<const Points3f>& queries, int num_threads = 1) const;
  // The same in `order` (a permutation of the query rows; empty = row order); "previous" is the
  // previous query in that order.
  Eigen::VectorXi Nearest(const Eigen::Ref<const Points3f>& queries, const std::vector<int>& order,
                          int num_threads) const;

 private:
  // The queries order[begin, end) (row order when `order` is null), answered into rows of `out`
  // (row-major, Q × k for SearchChunk, Q for NearestChunk). Single-threaded.
  void SearchChunk(const Eigen::Ref<const Points3f>& queries, int k, const int* order, int begin, int end,
                   int* out) const;
  void NearestChunk(const Eigen::Ref<const Points3f>& queries, const int* order, int begin, int end, int* out) const;
  // Batches the searches of all levels and stages into one parallel loop (two joins per frame,
  // trees then queries, instead of one per search: on an oversubscribed machine each join waits
  // for a scheduler slot).
  friend util::Result<PointPyramid> BuildPointPyramid(const Points3f& points, const PyramidOptions& options,
                                                      const cv::Mat& xyz_map, int num_threads);

  KdTree<float> tree_;
};

// Parameters of the pyramid and the fusion indices. Defaults are the reference's: RandLA-Net
// k_n = 16, sub-sampling ratio 4 at each of 4 levels; FFB6D encoder strides [4, 8, 8, 8],
// decoder strides [4, 2, 2], 16 pixels per point.
struct PyramidOptions {
  int num_levels = 4;                               // 0 = no pyramid
  int num_neighbours = 16;                          // k of the per-level kNN (and of the pooling rows)
  int sub_sampling_ratio = 4;                       // N_{l+1} = floor(N_l / ratio)
  int leaf_size = 16;                               // kd-tree leaf size (speed only; results do not depend on it)
  bool fusion_indices = false;                      // also build the FFB6D fusion indices (DFTr does not use them)
  std::vector<int> encoder_strides = {4, 8, 8, 8};  // one per level: stage ds_l
  std::vector<int> decoder_strides = {4, 2, 2};     // up to num_levels − 1: stage up_j
  int fusion_neighbours = 16;                       // pixels per point (r2p)
};

// The index structures over the sampled points (Observation::pyramid). Plain value type.
struct PointPyramid {
  struct Level {
    Eigen::MatrixXi neighbours;  // N_l × k: the k nearest level-l points of each level-l point
    Eigen::MatrixXi pool;        // N_{l+1} × k: the first N_{l+1} rows of neighbours (max-pooling)
    Eigen::VectorXi upsample;    // N_l: the nearest level-(l+1) point of each level-l point
    int num_points = 0;          // N_l
  };
  // One [FFB6D] fusion stage: a point set against the full-resolution xyz map sampled at
  // pixels (stride·row, stride·column), row < H / stride, column < W / stride (integer
  // division), invalid pixels included as (0, 0, 0), as the reference does.
  struct FusionStage {
    std::string name;  // "ds0" … "ds3", "up0" … "up2"
    int stride = 0;
    int map_rows = 0, map_cols = 0;   // H / stride, W / stride
    int num_points = 0;               // the stage's points: the first num_points sampled points
    Eigen::MatrixXi point_to_pixels;  // num_points × k: nearest pixels of each point (r2p_*_nei_idx)
    Eigen::VectorXi pixel_to_point;   // map_rows·map_cols: nearest point of each pixel (p2r_*_nei_idx)
  };
  std::vector<Level> levels;        // levels[l].num_points = N_l, N_0 = number of sampled points
  std::vector<FusionStage> fusion;  // ds0 … ds{L−1}, then up0 …; empty unless requested
};

// Builds the pyramid over `points` (N_0 × 3, metres) as the reference loaders do: level l keeps
// the first N_l points, N_{l+1} = floor(N_l / ratio); neighbours = kNN within the level (the
// point itself included: distance 0 comes first, or after an identical point with a smaller
// index, e.g. a wrap-padding duplicate); pool = the first N_{l+1} rows of neighbours; upsample =
// the 1-NN of each level-l point among the level-(l+1) points.
// With options.fusion_indices, also the fusion stages against `xyz_map` (CV_32FC3, metres, as
// BackProject writes it): encoder stage ds_l uses the level-(l+1) points (N_{l+1}: 3200, 800,
// 200, 50 for 12 800 points) at encoder_strides[l]; decoder stage up_j uses the level-(L−1−j)
// points (200, 800, 3200) at decoder_strides[j]. point_to_pixels = the fusion_neighbours nearest
// pixels of each point, pixel_to_point = the nearest point of each pixel.
// One kd-tree per level and one per distinct stride, built once.
// Errors: kInvalidArgument for options out of range, a level with fewer than num_neighbours
// points (or N_L < 1), stride lists of the wrong length, a pixel map with fewer pixels than
// fusion_neighbours, or a missing or wrongly typed xyz_map when fusion indices are requested.
// Thread-safety: reentrant. Complexity: about Σ_l N_l · (log N_l + k) for the pyramid (17 000
// 16-NN and 17 000 1-NN queries for 12 800 points) plus one 1-NN query per pixel per stage.
util::Result<PointPyramid> BuildPointPyramid(const Points3f& points, const PyramidOptions& options,
                                             const cv::Mat& xyz_map = cv::Mat(), int num_threads = 1);

}  // namespace posevote::geometry
