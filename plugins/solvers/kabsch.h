// solver/kabsch: weighted least-squares rigid fit without scale (Kabsch / Umeyama) with the
// reflection fix, the pose fit of PVN3D, FFB6D and DFTr (docs/references.md §3.6, `best_fit_transform`).
//
// Given model points a_i (object frame, m) and voted keypoints b_i (camera frame, m), finds
// the proper rotation R and translation t (cam_from_obj: x_cam = R x_obj + t) that minimise
//   Σ_i w_i ‖R a_i + t − b_i‖².
// With ā, b̄ the weighted means, H = Σ w_i (a_i − ā)(b_i − b̄)ᵀ = U S Vᵀ, R = V Uᵀ; when
// det R < 0 the last column of V is negated (the reference's "negate the last row of Vᵀ",
// Umeyama's S = diag(1, 1, −1)), and t = b̄ − R ā.
//   W. Kabsch, "A solution for the best rotation to relate two sets of vectors", Acta Cryst. A32, 1976.
//   S. Umeyama, "Least-squares estimation of transformation parameters between two point
//   patterns", IEEE TPAMI 13(4), 1991.
// Everything is computed in double. Cost: O(N) plus one 3×3 SVD and two 3×3 eigen-solves.
// Thread-safety: FitRigid is a pure function; KabschSolver's methods are const and keep no
// mutable state, so one instance may serve many threads.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/geometry/types.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::solvers {

// When a point set carries too little information for a unique rotation. Extents are the
// weighted RMS spreads of a centred point set along its principal axes (square roots of the
// eigenvalues of its weighted covariance), in metres.
struct RigidFitTolerances {
  double collinear_tolerance = 1e-3;  // collinear when the second extent < this × the largest
  double min_extent_m = 1e-6;         // coincident when the largest extent < this (m)
};

// The weighted rigid fit above: `source` (N × 3, e.g. object frame) onto `target` (N × 3,
// e.g. camera frame), row i onto row i, returning target_from_source. `weights` (N, ≥ 0)
// weigh the rows; rows of weight 0 are left out and not read (they may hold NaN).
// Errors: kInvalidArgument for mismatched sizes or a negative, non-finite weight or point;
// kDegenerate for fewer than 3 rows of positive weight, or when either set is coincident or
// collinear under `tolerances`.
util::Result<geometry::Rigid3d> FitRigid(const Points3d& source, const Points3d& target, const Eigen::VectorXd& weights,
                                         const RigidFitTolerances& tolerances = {});

enum class KabschWeighting { kNone, kSpread };

struct KabschOptions {
  KabschWeighting weighting = KabschWeighting::kNone;  // none: every usable field weighs 1 (the reference); spread: w = 1/(s² + floor²)
  double spread_floor_m = 0.001;   // added in quadrature to each field's spread (m), bounds the weights
  double collinear_tolerance = 1e-3;
  double min_extent_m = 1e-6;
};

config::OptionsSchema<KabschOptions> KabschSchema();

class KabschSolver final : public pipeline::PoseSolver {
 public:
  // kInvalidArgument with KabschSchema()'s message for options it refuses.
  static util::Result<std::unique_ptr<KabschSolver>> Create(const KabschOptions& options);

  // Fits to the usable fields (those whose field_status is OK). Spread weighting reads
  // keypoints.spread_m, else the covariances' traces (see SpreadWeights). Errors: as
  // FitRigid, plus kInvalidArgument for invalid options and kFailedPrecondition for spread
  // weighting without spreads or covariances.
  util::Result<geometry::Rigid3d> Solve(const Points3d& model_points,
                                        const pipeline::Keypoints& keypoints) const override;

  std::vector<std::string> Requires() const override;
  std::vector<std::string> Provides() const override;

 private:
  explicit KabschSolver(const KabschOptions& options);
  KabschOptions options_;
  bool spread_weighting_ = false;
};

}  // namespace posevote::solvers
