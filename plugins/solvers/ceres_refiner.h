// refiner/ceres: robust non-linear least-squares refinement of cam_from_obj with Ceres.
//
// Unknowns: the rotation as a unit quaternion q (Eigen order x, y, z, w, on
// ceres::EigenQuaternionManifold) and the translation t (m); x_cam = R(q) x_obj + t.
// Residuals (all in metres, so `scale_m` means the same for both):
//   keypoints       r_f = s · W_f (R a_f + t − b_f) for each usable field f: model point a_f
//                   (object frame), voted keypoint b_f (camera frame). With covariances (and
//                   use_covariance) W_f = L_f⁻¹ where L_f L_fᵀ = Σ_f + floor² I is the Cholesky
//                   factor, and s is the median of sqrt(trace(Σ_f + floor² I) / 3), so that
//                   isotropic equal covariances give r_f = R a_f + t − b_f exactly; without
//                   covariances W_f = I, s = 1.
//   point-to-plane  r_j = (R n_k) · (p_j − (R v_k + t)) for observed object points p_j
//                   (RefineInput::votes->PointsMatrix(), camera frame, at most max_points spread
//                   evenly) and the model vertex v_k nearest to R⁻¹(p_j − t), with unit normal
//                   n_k (object frame; ModelNormals). Pairs farther apart than
//                   max_correspondence_m are dropped; the pairs are found again (kd-tree over
//                   the model vertices, built once per call) in each of outer_iterations.
//                   Each of the N pairs weighs point_to_plane_weight · max(F, 1) / N: the term's
//                   total weight is point_to_plane_weight times that of the F keypoints, whatever
//                   max_points is. The default 10 lets the surface decide the directions it
//                   fixes while the keypoints keep those it leaves free (a face seen head-on
//                   does not fix the in-plane motion); much larger weights let pairs that are
//                   still wrong in the first outer iteration drag the pose along the surface.
// Each residual goes through the robust loss ρ (Huber or Cauchy with scale `scale_m`, or
// none). Jacobians are analytic (residuals.h). Ceres' trust-region Levenberg–Marquardt with a
// dense QR solve (6 unknowns), one thread unless num_threads says otherwise, so results are
// deterministic. Cost: O(F + N log V) per Ceres iteration and outer iteration, plus the
// model's normals and kd-tree once per call (O(V log V); O(V k log V) when the normals have
// to be estimated).
//   S. Agarwal, K. Mierle et al., Ceres Solver, http://ceres-solver.org (2.1).
//   Y. Chen, G. Medioni, "Object modelling by registration of multiple range images", 1992
//   (point-to-plane).
// Thread-safety: Refine is const and builds every Ceres problem, kd-tree and normal set on
// the stack of the call; one instance may serve many threads.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::solvers {

enum class CeresLoss { kHuber, kCauchy, kNone };

struct CeresRefinerOptions {
  CeresLoss loss = CeresLoss::kHuber;   // huber | cauchy | none
  double scale_m = 0.005;               // robust loss scale (m)
  bool use_covariance = true;           // whiten keypoint residuals by the voter's covariances when present
  double covariance_floor_m = 0.001;    // floor² I is added to each covariance before whitening (m)
  bool point_to_plane = false;          // add point-to-plane residuals (needs votes and model)
  double point_to_plane_weight = 10.0;  // total weight of the point-to-plane term relative to the keypoints
  int max_points = 2000;                // observed points used for point-to-plane (0 = all)
  int outer_iterations = 3;             // correspondence searches (point-to-plane only)
  double max_correspondence_m = 0.02;   // observed-to-vertex pairs farther apart are dropped (m)
  int normal_neighbours = 16;           // k for estimating model normals when the model has neither normals nor faces
  int max_iterations = 50;              // Ceres iterations per solve
  int num_threads = 1;                  // Ceres threads
};

config::OptionsSchema<CeresRefinerOptions> CeresRefinerSchema();

class CeresRefiner final : public pipeline::PoseRefiner {
 public:
  // kInvalidArgument with CeresRefinerSchema()'s message for options it refuses.
  static util::Result<std::unique_ptr<CeresRefiner>> Create(const CeresRefinerOptions& options);

  // Uses the keypoint residuals when input.model_points and input.keypoints are given, and the
  // point-to-plane residuals when point_to_plane is on. Errors: kInvalidArgument for invalid
  // options, an improper or non-finite initial pose, mismatched sizes, non-finite points or
  // covariances that are not positive semi-definite; kFailedPrecondition when a needed input
  // is missing or nothing is left to fit; kDegenerate for fewer than 3 usable keypoints
  // without point-to-plane, or too few residuals in all; kInternal when Ceres gives no usable
  // solution. The report is "<F> keypoint + <N> point-to-plane residuals, <k> outer
  // iteration(s); <Ceres BriefReport of the last solve>"; iterations counts every Ceres step.
  util::Result<pipeline::RefineResult> Refine(const pipeline::RefineInput& input) const override;

  std::vector<std::string> Requires() const override;
  std::vector<std::string> Provides() const override;

 private:
  explicit CeresRefiner(const CeresRefinerOptions& options);
  CeresRefinerOptions options_;
};

}  // namespace posevote::solvers
