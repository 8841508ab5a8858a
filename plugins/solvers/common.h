// Input checks and small helpers shared by the solver family (solver/kabsch, refiner/ceres,
// refiner/icp). Everything here is a pure function: thread-safe, no state.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "posevote/geometry/types.h"
#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::solvers {

// The fields a solver or refiner may use: the rows f of `model_points` (object frame) and
// `keypoints.positions` (camera frame) whose keypoints.field_status[f] is OK (every row when
// field_status is empty). Rows that are left out are not inspected, so a voter may put NaN
// there. Errors (kInvalidArgument): row counts differ, field_status has the wrong size, or a
// usable row is not finite.
util::Result<std::vector<int>> UsableFields(const Points3d& model_points, const pipeline::Keypoints& keypoints);

// OK when `pose` is finite and its rotation is proper (‖RᵀR − I‖∞ ≤ 1e-6, det R > 0);
// kInvalidArgument naming `what` otherwise.
util::Status CheckPose(const geometry::Rigid3d& pose, std::string_view what);

// min(total, max_count) indices spread evenly over [0, total) (i·total / count, rounded
// down); all indices when max_count ≤ 0 or total ≤ max_count. Deterministic, so refiners
// give the same result on every run.
std::vector<int> EvenSubsample(int total, int max_count);

// Per-field weights for spread weighting, in 1/m²: w_f = 1 / (s_f² + floor_m²), where s_f is
// keypoints.spread_m[f] when the voter wrote spreads, else the RMS per-axis standard
// deviation sqrt(trace(Σ_f) / 3) of keypoints.covariances[f]. One weight per entry of
// `fields`. kFailedPrecondition when the keypoints carry neither; kInvalidArgument for a
// negative or non-finite spread or covariance trace of a usable field.
util::Result<std::vector<double>> SpreadWeights(const pipeline::Keypoints& keypoints, const std::vector<int>& fields,
                                                double floor_m);

}  // namespace posevote::solvers
