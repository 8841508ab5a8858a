// Several instances of one object in a frame: the per-point center votes of a class, clustered
// by MeanShift (the pipeline's `instances:` option, Pipeline::SplitVotes).
//
// [PVN3D] separates the instances of a class by clustering the points' predicted centers
// q_i = p_i − o_ctr,i with MeanShift; its released evaluation code (MeanShiftTorch, a Gaussian
// kernel, stop when no mode moves by more than 10⁻³ of the bandwidth or after 300 iterations)
// keeps only the largest cluster, the one-instance case. Here every mode with enough points is
// an instance, and the bandwidth is relative to the object (h = bandwidth_rel · diameter) rather
// than PVN3D's fixed 0.08 m, so one setting serves objects of any size.
//
// ClusterCenters, step by step:
//   1. Seeds: every center, or every s-th (s = ⌈M / max_seeds⌉) when there are more than
//      max_seeds (the cost is seeds × M per iteration).
//   2. Each seed x climbs the Gaussian kernel density: x ← Σ_j w_j q_j / Σ_j w_j with
//      w_j = exp(−½‖q_j − x‖² / h²) over all M centers (no truncation), until it moves less than
//      10⁻³·h, at most 300 times (geometry::MeanShiftClimber, classic with stop_each: the
//      voter's climb, single-precision kernel with double accumulation, modes within ~1e-8·h
//      of a double evaluation).
//   3. The converged seeds are ranked by their support (centers within h of them), ties by seed
//      order; a seed within h of a better-ranked kept mode is merged into it.
//   4. Every center goes to its nearest mode; modes are then sorted by their member count,
//      largest first (ties: the better-ranked mode first).
// Non-finite centers take part in nothing (assignment −1).
//
// Frames and units: camera frame, metres. Thread-safety: pure functions. Complexity:
// O(iterations · min(M, max_seeds) · M) for M centers.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "posevote/geometry/types.h"

namespace posevote::pipeline {

// The pipeline's `instances:` section.
struct InstanceOptions {
  int max = 1;                 // instances per object and frame; 1 = one per class, no clustering
  double bandwidth_rel = 0.2;  // MeanShift bandwidth h = bandwidth_rel × the object's diameter
  int min_points = 20;         // a cluster with fewer points is no instance ([PVN3D]'s min_cnt = 20)
};

struct CenterClusters {
  std::vector<Eigen::Vector3d> modes;  // by decreasing member count
  std::vector<int> members;            // per mode: the centers assigned to it
  std::vector<int> assignment;         // per center: its mode's index, −1 for a non-finite center
};

// MeanShift clustering of `centers` (M × 3, metres) with bandwidth `bandwidth_m` > 0 (see the
// file comment). M = 0 gives no modes.
CenterClusters ClusterCenters(const Points3d& centers, double bandwidth_m, int max_seeds = 256);

}  // namespace posevote::pipeline
