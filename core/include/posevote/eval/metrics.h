// Pose-error metrics: ADD, ADD-S, ADD(-S), rotation and translation errors, the "0.1·diameter"
// accuracy and the YCB-Video AUC, with the definitions of bop_toolkit's pose_error.py and of the
// PoseCNN / PVN3D / FFB6D evaluation code (docs/references.md §8.1, §8.4, §4.4).
//
// Units: metres (and degrees for rotations). Poses are cam_from_obj: x_cam = R·x_obj + t.
// `model_points` are object-frame points, one per row (BOP's models_eval vertices, YCB-Video's
// points.xyz, or a mesh's vertices); they must not be empty (PV_CHECK). The functions compute in
// double and are pure, so they are safe to call from several threads at once.
//
// These functions do not apply the shortcut of bop_toolkit's eval_calc_errors.py, which sets
// ADD/ADD-S to +∞ when ‖t_e − t_g‖ ≥ diameter; a caller that needs BOP parity applies it.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <span>

#include "posevote/geometry/types.h"

namespace posevote::eval {

// ADD [Hinterstoisser et al., ACCV 2012]: (1/n) Σ_i ‖(R_e p_i + t_e) − (R_g p_i + t_g)‖. O(n).
double AddError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth);

// ADD-S / ADI: (1/n) Σ_i min_j ‖(R_g p_i + t_g) − (R_e p_j + t_e)‖. Each ground-truth-posed point
// takes its nearest estimate-posed point (the direction bop_toolkit, PoseCNN and FFB6D use; the
// reverse direction gives another number). Exact nearest neighbours with the AddSIndex of the
// model: the 16 most recently used models' indexes are cached, keyed by the points' content
// (a full byte comparison, O(n), against a copy), so a caller that scores many poses of a few
// models (apps' ScoreFrame) builds each tree once. O(n log n) per call, plus the build on a cache
// miss. Thread-safe (the cache is locked; the trees are shared read-only).
double AddSError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth);

// ADD-S against a k-d tree over the model points in the object frame, built once per model and
// reused for every pose pair. Rigid motions keep distances, so
//   min_j ‖(R_g p_i + t_g) − (R_e p_j + t_e)‖ = min_j ‖q_i − p_j‖,  q_i = R_eᵀ(R_g p_i + t_g − t_e),
// and the tree does not depend on the poses. The tree is geometry::KdTree<double> (geometry/kdtree.h,
// leaves of 32); the queries run in its leaf order, each seeded with its own counterpart p_i (a
// candidate), and the minimum is exact. The
// result equals AddSErrorBruteForce up to the rounding of the frame change (≈1e-16 relative);
// equal rotations make the frame change exactly a translation, so equal poses give exactly 0.
// Thread-safety: Error() is const and safe to call concurrently.
class AddSIndex {
 public:
  explicit AddSIndex(const Points3f& model_points);  // not empty (PV_CHECK); O(n log n)
  AddSIndex(AddSIndex&&) noexcept;
  AddSIndex& operator=(AddSIndex&&) noexcept;
  ~AddSIndex();

  double Error(const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth) const;  // O(n log n)

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The same by brute force, O(n²): the reference for tests.
double AddSErrorBruteForce(const Points3f& model_points, const geometry::Rigid3d& estimate,
                           const geometry::Rigid3d& truth);

// ADD(-S): ADD-S for a symmetric object, ADD otherwise. Which objects count as symmetric is the
// dataset's convention (YCB-Video in PVN3D/FFB6D: ids 13, 16, 19, 20, 21; LineMOD: 10, 11).
double AddOrAddSError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth,
                      bool symmetric);

// Angle of R_e R_gᵀ in degrees, in [0, 180]. bop_toolkit's `re` is
// acos(clamp((tr(R_e R_gᵀ) − 1)/2, −1, 1)); this evaluates the same angle as
// atan2(‖vee(M − Mᵀ)‖/2, (tr M − 1)/2), M = R_e R_gᵀ, which agrees for rotation matrices and keeps
// full precision near 0° and 180°.
double RotationErrorDeg(const Eigen::Matrix3d& estimate, const Eigen::Matrix3d& truth);

// ‖t_e − t_g‖ (m): bop_toolkit's `te`.
double TranslationErrorM(const Eigen::Vector3d& estimate, const Eigen::Vector3d& truth);

// The classic criterion: correct iff error < fraction·diameter (strict; 0.1 for LineMOD).
bool IsCorrectByDiameter(double error_m, double diameter_m, double fraction = 0.1);

// Fraction of `errors` strictly below `threshold` (e.g. ADD-S < 0.02 m, PoseCNN); 0 for no errors.
// A NaN error counts as wrong.
double AccuracyBelow(std::span<const double> errors, double threshold);

// The YCB-Video area under the accuracy–threshold curve, in percent, as PVN3D/FFB6D compute it
// (`cal_auc` + `VOCap`, from the PoseCNN toolbox): distances above max_threshold_m become +∞;
// the n distances are sorted and the k-th gets accuracy k/n; VOCap drops the +∞ entries,
// prepends (0, 0), appends (max_threshold_m, last accuracy), takes a running maximum and sums
// (r_k − r_{k−1})·a_k (a right-endpoint step integral), divided by max_threshold_m, times 100.
// Closed form with m finite sorted distances d_(1) ≤ … ≤ d_(m):
//   AUC = 100 · (max·m − Σ_{k<m} d_(k)) / (max·n),  and 0 when m = 0.
// Missed detections are passed as +∞ (a NaN counts as +∞) and still count in n. A distance of
// exactly max_threshold_m stays finite. The reference keeps the accuracies in float32; here they
// are double, so results differ by about 1e-7 relative. 0 for no distances or a non-positive
// max_threshold_m. O(n log n).
double YcbVideoAuc(std::span<const double> distances_m, double max_threshold_m = 0.1);

}  // namespace posevote::eval
