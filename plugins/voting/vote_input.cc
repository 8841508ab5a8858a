#include "voting/vote_input.h"

#include <limits>

namespace posevote::voting {

util::Status CheckVoteInput(const pipeline::VoteInput& input, std::string_view voter) {
  const std::string who = std::string(voter) + " (object " + std::to_string(input.obj_id) + "): ";
  const int num_points = input.num_points();
  const int num_fields = input.num_fields();
  if (num_fields == 0) return util::InvalidArgument(who + "no offset fields to vote");
  const pipeline::VoteView& view = input.view;
  const bool is_view = input.is_view();
  if (is_view && (input.points.size() > 0 || !input.offsets.empty() || !input.weights.empty())) {
    return util::InvalidArgument(who + "both owned votes and a view of votes");
  }
  if (is_view && view.points.size() % 3 != 0) {
    return util::InvalidArgument(who + "the viewed points have " + std::to_string(view.points.size()) +
                                 " floats, not 3 per point");
  }
  for (int f = 0; f < num_fields; ++f) {
    const Eigen::Index rows = is_view ? static_cast<Eigen::Index>(view.offsets[f].size() / 3) : input.offsets[f].rows();
    if (rows != num_points || (is_view && view.offsets[f].size() % 3 != 0)) {
      return util::InvalidArgument(who + "offsets[" + std::to_string(f) + "] has " + std::to_string(rows) +
                                   " rows for " + std::to_string(num_points) + " points");
    }
  }
  const std::size_t num_weights = is_view ? view.weights.size() : input.weights.size();
  if (num_weights != 0) {
    if (static_cast<int>(num_weights) != num_fields) {
      return util::InvalidArgument(who + std::to_string(num_weights) + " weight vectors for " +
                                   std::to_string(num_fields) + " fields");
    }
    for (int f = 0; f < num_fields; ++f) {
      const Eigen::Index size = is_view ? static_cast<Eigen::Index>(view.weights[f].size()) : input.weights[f].size();
      if (size != num_points) {
        return util::InvalidArgument(who + "weights[" + std::to_string(f) + "] has " + std::to_string(size) +
                                     " entries for " + std::to_string(num_points) + " points");
      }
    }
  }
  if (num_points == 0) return util::Degenerate(who + "the object has no points");
  return util::Status::Ok();
}

pipeline::Keypoints MakeKeypoints(int num_fields, bool with_covariance, bool with_condition) {
  pipeline::Keypoints keypoints;
  keypoints.positions = Points3d::Zero(num_fields, 3);
  if (with_covariance) keypoints.covariances.assign(num_fields, Eigen::Matrix3d::Zero());
  keypoints.spread_m.assign(num_fields, 0.0);
  keypoints.inlier_counts.assign(num_fields, 0);
  if (with_condition) keypoints.condition.assign(num_fields, std::numeric_limits<double>::infinity());
  keypoints.field_status.assign(num_fields, util::Status::Ok());
  return keypoints;
}

util::Result<pipeline::Keypoints> FinishVote(pipeline::Keypoints keypoints, const std::vector<bool>& voted,
                                             std::string_view voter, int obj_id) {
  for (bool v : voted) {
    if (v) return keypoints;
  }
  std::string message = std::string(voter) + " (object " + std::to_string(obj_id) + "): no field could be voted";
  for (const util::Status& status : keypoints.field_status) message += "; " + status.message();
  return util::Degenerate(message);
}

std::string FieldMessage(int field, std::string_view message) {
  return "field " + std::to_string(field) + ": " + std::string(message);
}

}  // namespace posevote::voting
