// The weighted least-squares intersection of 3-D vote lines: the solve of weighted vector-wise
// voting [DFTr], shared by voter/wvwv and by the refit of voter/ransac.
//
// Vote i of a field is the line through the point p_i along the offset o_i (offset = point −
// keypoint; only its direction v_i = o_i/‖o_i‖ matters, and its sign does not), with weight
// c_i. The keypoint is
//   x* = argmin_x E(x),  E(x) = Σ_i c_i ‖(I − v_i v_iᵀ)(x − p_i)‖²,
// whose normal equations are A x = b with A = Σ c_i (I − v_i v_iᵀ) (3 × 3, symmetric PSD) and
// b = Σ c_i (I − v_i v_iᵀ) p_i [DFTr, released `linear_decode_point`]. The reference solves them
// with np.linalg.lstsq, i.e. the minimum-norm least-squares solution when A is rank-deficient
// (all lines parallel); SolveLines does the same through a symmetric eigendecomposition.
//
// Frames and units: camera frame, metres. Products and sums are double; they are taken about an
// origin (the centroid of the object's points) so that the residual E(x*) = x*ᵀAx* − 2bᵀx* + s
// cancels little. Unusable votes (NaN/inf, zero offset, weight ≤ 0; vote_input.h) are skipped.
//
// Two ways to accumulate, both one pass with no allocation:
//   SweepLines       all M votes of all F fields, point-major: each block of points is read and
//                    converted once and then serves every field ("one pass over memory for all
//                    keypoints of an object"); O(F·M).
//   AccumulateLines  a subset of one field's votes given by indices (top-k, RANSAC inliers); O(n).
// The loops run on 4-wide double vectors, built for baseline x86-64 and for AVX2+FMA (function
// target attributes, chosen at run time; no Eigen type crosses them). Thread-safety: free
// functions without state.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <vector>

#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::voting {

enum class RobustLoss { kNone, kHuber, kCauchy };

// Iteratively reweighted least squares: each vote's weight c_i is multiplied by ψ(r_i)/r_i, with
// r_i the distance from `estimate` to line i: Huber 1 for r ≤ s else s/r; Cauchy 1/(1 + r²/s²).
struct LineReweighting {
  RobustLoss loss = RobustLoss::kNone;
  double scale_m = 0.01;           // s (m)
  double estimate[3] = {0, 0, 0};  // current keypoint, relative to the origin (m)
};

// The sufficient statistics of E(x) about the origin (p_i relative to it, u_i = c_i/‖o_i‖²):
//   A = Σ c_i I − u_i o_i o_iᵀ,  b = Σ c_i p_i − u_i (o_i·p_i) o_i,  s = Σ c_i ‖p_i‖² − u_i (o_i·p_i)²,
//   E(x) = xᵀAx − 2bᵀx + s.
struct LineMoments {
  double a[6] = {0, 0, 0, 0, 0, 0};  // A: xx xy xz yy yz zz
  double b[3] = {0, 0, 0};
  double s = 0;
  double weight = 0;  // Σ c_i = trace(A)/2
  int count = 0;      // usable votes
};

// One field's votes as raw arrays (M rows each).
struct LineField {
  const float* points = nullptr;   // M × 3 row-major, camera frame (m)
  const float* offsets = nullptr;  // M × 3 row-major, point − keypoint (m)
  const float* weights = nullptr;  // M confidences, or null for all 1
  double origin[3] = {0, 0, 0};    // accumulation origin (camera frame, m)
};

// The field's arrays of M points (row-major M × 3) about `origin`; `weights` may be null.
LineField MakeLineField(const float* points, const float* offsets, const float* weights, const Eigen::Vector3d& origin);

// The centroid of the finite rows of an M × 3 row-major array (zero when none is finite).
Eigen::Vector3d FiniteCentroid(const float* points, int num_points);

// Usable votes among indices[0..n) (all n votes when null) whose line passes within radius_m of
// `centred` (relative to the origin). One pass, O(n).
int CountLineInliers(const LineField& field, const int* indices, int n, const Eigen::Vector3d& centred,
                     double radius_m);

// The votes indices[0..n) of one field.
LineMoments AccumulateLines(const LineField& field, const int* indices, int n,
                            const LineReweighting* reweighting = nullptr);

// One field's share of a SweepLines pass.
struct LineSweep {
  const float* offsets = nullptr;  // M × 3 row-major
  const float* weights = nullptr;  // M, or null for all 1
  LineReweighting reweighting;     // loss kNone: plain weights
  bool active = true;              // inactive fields are skipped (their moments are left alone)
  LineMoments moments;             // output
};

// All num_points votes of every active field in `sweeps`, in one pass over `points`.
void SweepLines(const float* points, int num_points, const double origin[3], std::vector<LineSweep>& sweeps);

// Eigenvalues below kRankTolerance·λ_max(A) count as zero (pseudo-inverse behaviour).
inline constexpr double kRankTolerance = 1e-9;

struct LineSolution {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // camera frame (m), never NaN
  Eigen::Vector3d centred = Eigen::Vector3d::Zero();   // the same, relative to the origin
  // σ̂²·A⁺ (m²) with σ̂² = E(x*)/max(2n − 3, 1): each line constrains 2 directions and x has 3
  // unknowns, so σ̂² is the unbiased per-direction residual variance of a unit-weight vote and
  // σ̂²A⁻¹ the usual least-squares covariance. Zero along the null space of a singular A.
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  double spread_m = 0;  // sqrt(E(x*)/Σc_i): the weighted RMS point-to-line distance (m)
  double condition = std::numeric_limits<double>::infinity();  // λ_max(A)/λ_min(A); inf if singular
  int rank = 0;                                                // rank of A under kRankTolerance
  int count = 0;                                               // votes used
  int inliers = 0;      // votes used; with IRLS those whose line passes within scale_m of the position
  util::Status status;  // kDegenerate: no votes, one vote, or rank < 3 (parallel lines)
};

// Solves the normal equations of `moments` (taken about `origin`). When A is rank-deficient the
// position is the minimum-norm solution in the camera frame, like lstsq on the uncentred system.
LineSolution SolveLines(const LineMoments& moments, const Eigen::Vector3d& origin);

struct RobustSettings {
  RobustLoss loss = RobustLoss::kNone;
  double scale_m = 0.01;
  int iterations = 10;  // reweightings at most; a field stops when a step moves < kIrlsStepTolerance_m
};
inline constexpr double kIrlsStepTolerance_m = 1e-7;

// The plain solve of the votes indices[0..n) and, unless loss is kNone, up to `iterations` IRLS
// reweightings started from it, each one pass over those votes. Spread and covariance use the
// final weights.
LineSolution VoteLines(const LineField& field, const int* indices, int n, const RobustSettings& robust);

// The same for all votes of every field of `input` (checked by CheckVoteInput), each pass a
// SweepLines over the fields still moving.
std::vector<LineSolution> VoteAllLines(const pipeline::VoteInput& input, const Eigen::Vector3d& origin,
                                       const RobustSettings& robust);

// Writes `solution` into row `field` of `keypoints` (made by MakeKeypoints with covariances and
// condition); the field's status message gets the "field f: " prefix.
void StoreLineSolution(const LineSolution& solution, int field, pipeline::Keypoints& keypoints);

}  // namespace posevote::voting
