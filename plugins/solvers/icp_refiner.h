// refiner/icp: PCL's iterative closest point, the baseline behind the "+ICP" rows of the
// PVN3D / FFB6D papers (PVN3D `eval_icp.py` refines the voted pose with ICP on the
// segmented cloud; docs/references.md §6 item 12).
//
// Source = the model vertices (object frame, at most max_points spread evenly) posed by the
// initial cam_from_obj; target = the observed object points RefineInput::votes->PointsMatrix()
// (camera frame, at most max_points spread evenly). ICP finds the correction T (camera frame)
// with T · source ≈ target and returns T · cam_from_obj.
//   point_to_point  pcl::IterativeClosestPoint (SVD step)
//                   P. Besl, N. McKay, "A method for registration of 3-D shapes", TPAMI 1992.
//   point_to_plane  pcl::IterativeClosestPointWithNormals (linearised point-to-plane step on
//                   the target's normals, which are estimated from the observed points with
//                   normal_neighbours-NN plane fits; points without a normal are dropped)
//                   Y. Chen, G. Medioni, "Object modelling by registration of multiple range
//                   images", IVC 1992; K.-L. Low, "Linear least-squares optimization for
//                   point-to-plane ICP surface registration", TR04-004, UNC 2004.
// Correspondences farther apart than max_correspondence_m are rejected; ICP stops after
// max_iterations or when one step moves the pose by less than transformation_epsilon
// (squared translation, m²; rotation cosine within 1 − transformation_epsilon). PCL works in
// float, so the result is accurate to about 1e-6 relative to the object's size.
// Thread-safety: Refine is const; every PCL object lives on the call's stack.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::solvers {

enum class IcpMethod { kPointToPoint, kPointToPlane };

struct IcpRefinerOptions {
  IcpMethod method = IcpMethod::kPointToPoint;  // point_to_point | point_to_plane
  int max_iterations = 500;               // as PVN3D's ICP
  double max_correspondence_m = 0.02;     // pairs farther apart are rejected (m)
  double transformation_epsilon = 1e-9;   // convergence: squared translation step (m²)
  int max_points = 2000;                  // per cloud, spread evenly (0 = all)
  int normal_neighbours = 16;             // k for the target normals (point_to_plane)
};

config::OptionsSchema<IcpRefinerOptions> IcpRefinerSchema();

class IcpRefiner final : public pipeline::PoseRefiner {
 public:
  // kInvalidArgument with IcpRefinerSchema()'s message for options it refuses.
  static util::Result<std::unique_ptr<IcpRefiner>> Create(const IcpRefinerOptions& options);

  // Needs input.votes (observed points) and input.model (vertices). Errors:
  // kInvalidArgument for invalid options, an improper initial pose or non-finite points;
  // kFailedPrecondition for a missing input; kDegenerate for fewer than 3 points in either
  // cloud or when ICP runs out of correspondences. The report names the method, PCL's
  // convergence state, the iterations and the fitness (mean squared source-to-target
  // distance of the pairs within max_correspondence_m, m²).
  util::Result<pipeline::RefineResult> Refine(const pipeline::RefineInput& input) const override;

  std::vector<std::string> Requires() const override;
  std::vector<std::string> Provides() const override;

 private:
  explicit IcpRefiner(const IcpRefinerOptions& options);
  IcpRefinerOptions options_;
  bool point_to_plane_ = false;
};

}  // namespace posevote::solvers
