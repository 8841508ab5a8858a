// The BOP'19 pose-error functions: VSD, MSSD and MSPD, the symmetry set they minimise over, and
// the two shortcuts of bop_toolkit's eval_calc_errors.py (docs/references.md §8.1; bop_toolkit
// bop_toolkit_lib/{pose_error,visibility,misc}.py).
//
// Units: metres, pixels; poses are cam_from_obj (x_cam = R·x_obj + t). Depth images are
// CV_32FC1 in metres, 0 = no depth (the units of io::BopFrame::depth and of the rasteriser);
// bop_toolkit works in mm, so every threshold here is the BOP value / 1000 (δ = 15 mm is
// 0.015 m). Model points are object-frame rows (BOP's models_eval vertices), not empty
// (PV_CHECK).
//
// Thread-safety: all functions are pure; safe to call concurrently.
#pragma once

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <span>
#include <vector>

#include "posevote/eval/bop_score.h"
#include "posevote/geometry/mesh.h"
#include "posevote/geometry/types.h"
#include "posevote/io/bop.h"
#include "posevote/util/status.h"

namespace posevote::eval {

// --- Symmetries ------------------------------------------------------------------------------

// bop_toolkit's misc.get_symmetry_transformations: S starts as {identity} ∪ the discrete
// symmetries (obj_from_obj, metres). Each continuous symmetry (axis a, offset o) is discretised
// into N = ceil(π / max_sym_disc_step) rotations R_k = Rot(a, k·2π/N), k = 0..N−1, with
// t_k = o − R_k·o (315 steps for the default 0.01); the result is every composition
// (R_k·R_d, R_k·t_d + t_k) of a continuous step with a discrete element, in the order
// "for each discrete element, for each continuous step" (several continuous symmetries are
// concatenated into one step list, as bop_toolkit does). Without continuous symmetries it is the
// discrete set. The identity is always the first element. The axis is normalised before use
// (bop_toolkit's rotation_matrix does the same). O(|S|).
std::vector<geometry::Rigid3d> SymmetryTransformations(const io::BopModelInfo& info, double max_sym_disc_step = 0.01);

// Of the poses truth∘S (S in `symmetries`; the identity alone when it is empty), the one whose
// posed `fields` (F × 3, object frame) are nearest `voted` (F × 3, camera frame) in mean distance:
// those posed fields and that mean distance. The keypoint error of a symmetric object (its
// keypoints are defined only up to its symmetries), and the true keypoints an overlay draws. O(|S|·F).
struct NearestFields {
  Points3d fields;
  double mean_error = 0;
};
NearestFields NearestSymmetricFields(const Points3d& voted, const geometry::Rigid3d& truth, const Points3d& fields,
                                     std::span<const geometry::Rigid3d> symmetries);

// --- MSSD and MSPD -------------------------------------------------------------------------

// MSSD [BOP'19]: min over (R_s, t_s) ∈ symmetries of max_i ‖(R_e p_i + t_e) − (R_g (R_s p_i + t_s)
// + t_g)‖, in metres. `symmetries` must hold at least one transform (PV_CHECK; pass
// SymmetryTransformations(info), whose first element is the identity). The inner maximum of a
// symmetry stops as soon as it exceeds the best value so far, which changes the work, not the
// result. O(|S|·n) at most.
double MssdError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth,
                 std::span<const geometry::Rigid3d> symmetries);

// MSPD [BOP'19]: the same minimum of maxima over the 2D distances ‖π(x^e_i) − π(x^{g,s}_i)‖ in
// pixels, with π the plain pinhole projection (u = fx·X/Z + cx, v = fy·Y/Z + cy) through
// `camera`, without the 640/width rescaling that scoring applies (BopMspdScale). O(|S|·n) at most.
double MspdError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth,
                 std::span<const geometry::Rigid3d> symmetries, const geometry::CameraIntrinsics& camera);

// proj (bop_toolkit's pose_error.proj; the LineMOD "2D Projection" metric, correct below 5 px):
// the mean over the model points of ‖π(x^e_i) − π(x^g_i)‖ in pixels, π as for MSPD. No
// symmetries (the metric is for asymmetric objects, as ADD). O(n).
double ProjError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth,
                 const geometry::CameraIntrinsics& camera);

// The brute-force forms of MSSD and MSPD: every symmetry, every point, no early exit (tests).
double MssdErrorBruteForce(const Points3f& model_points, const geometry::Rigid3d& estimate,
                           const geometry::Rigid3d& truth, std::span<const geometry::Rigid3d> symmetries);
double MspdErrorBruteForce(const Points3f& model_points, const geometry::Rigid3d& estimate,
                           const geometry::Rigid3d& truth, std::span<const geometry::Rigid3d> symmetries,
                           const geometry::CameraIntrinsics& camera);

// --- VSD -----------------------------------------------------------------------------------

// BOP'19 settings: δ = 15 mm (5 mm for ITODD), τ ∈ {0.05, 0.10, …, 0.50}, normalised by the
// diameter, step cost.
struct VsdOptions {
  double delta_m = 0.015;                        // visibility tolerance δ (metres)
  std::vector<double> taus = BopFractionList();  // misalignment tolerances τ
  bool normalized_by_diameter = true;            // τ is a fraction of the diameter (else metres)
};

// Distance image (CV_64FC1, metres): the Euclidean distance from the camera centre of each
// pixel's 3D point, depth·sqrt(((u − cx)/fx)² + ((v − cy)/fy)² + 1) with u, v the integer column
// and row (bop_toolkit's depth_im_to_dist_im_fast); 0 stays 0. `depth` is CV_32FC1 (PV_CHECK).
cv::Mat DepthToDistance(const cv::Mat& depth, const geometry::CameraIntrinsics& camera);

// VSD from the three depth images (CV_32FC1, metres, same size; PV_CHECK), one error per τ of
// `options`, each in [0, 1]:
//   D = the distance images; V_gt = (D_gt > 0) ∧ ((D_gt − D_test ≤ δ) ∨ (D_test = 0));
//   V_est = [(D_est > 0) ∧ ((D_est − D_test ≤ δ) ∨ (D_test = 0))] ∨ [V_gt ∧ (D_est > 0)]
//   (the "bop19" visibility: missing test depth counts as visible; the masks are
//   io::EstimateVisibleMaskBop19's, the ones the BOP writer uses for scene_gt_info, which
//   compare in float32 like bop_toolkit, but in metres rather than mm);
//   U = V_gt ∪ V_est, I = V_gt ∩ V_est, d = |D_gt − D_est| on I (÷ diameter when normalised);
//   e_τ = (#{p ∈ I : d_p ≥ τ} + |U| − |I|) / |U|, and 1 for every τ when |U| = 0.
// O(pixels · (1 + |taus|)).
std::vector<double> VsdFromDepth(const cv::Mat& depth_test, const cv::Mat& depth_estimate, const cv::Mat& depth_truth,
                                 const geometry::CameraIntrinsics& camera, double diameter_m,
                                 const VsdOptions& options = {});

// VSD with the renderings made here: `mesh` is drawn alone at `estimate` and at `truth` with
// `camera` (its width × height must be the size of depth_test) by render::RenderDepth, then
// VsdFromDepth. Errors: those of render::RenderDepth; kInvalidArgument when depth_test is not
// CV_32FC1 of the camera's size.
util::Result<std::vector<double>> VsdError(const geometry::TriangleMesh& mesh, const geometry::Rigid3d& estimate,
                                           const geometry::Rigid3d& truth, const cv::Mat& depth_test,
                                           const geometry::CameraIntrinsics& camera, double diameter_m,
                                           const VsdOptions& options = {});

// --- The shortcuts of eval_calc_errors.py ---------------------------------------------------

// For ad/add/adi/mssd bop_toolkit sets the error to +∞ unless ‖t_e − t_g‖ < diameter.
bool SpheresOverlap(const Eigen::Vector3d& t_estimate, const Eigen::Vector3d& t_truth, double diameter_m);

// For vsd bop_toolkit sets every e_τ to 1 unless the projections of the bounding spheres (radius
// diameter/2) overlap: ‖t_e.xy/t_e.z − t_g.xy/t_g.z‖ < radius·(1/t_e.z + 1/t_g.z); false when
// either z is 0 (misc.overlapping_sphere_projections).
bool SphereProjectionsOverlap(const Eigen::Vector3d& t_estimate, const Eigen::Vector3d& t_truth, double radius_m);

// MSPD scoring rescales pixels to a 640-wide image: factor 640 / image_width (eval_calc_scores).
double BopMspdScale(int image_width);

}  // namespace posevote::eval
