#include "posevote/pipeline/types.h"

namespace posevote::pipeline {

Points3d ObjectModel::FieldPoints(bool with_center) const {
  Points3d fields(keypoints.rows() + (with_center ? 1 : 0), 3);
  fields.topRows(keypoints.rows()) = keypoints;
  if (with_center) fields.row(keypoints.rows()) = center.transpose();
  return fields;
}

}  // namespace posevote::pipeline
