// predictor/oracle: the FieldPrediction a perfect network would produce, computed from the
// frame's ground truth (poses and label map) and the objects' model keypoints, then degraded
// by a seeded noise model. It is the controlled input for voter experiments and the sanity
// check the papers run with ground truth: with zero noise, poses from oracle fields are exact.
//
// Per point i with ground-truth label l > 0 and field f (K keypoints, then the center):
//   offset o_fi = p_i − cam_from_obj_l · kp_f           (metres, reference sign)
// where cam_from_obj_l is the pose of the instance the point shows when the frame has an
// instance map (Observation::gt_instances: several instances of one object), else of the
// object's ground-truth entry (the last one, if it has several).
// Noise, applied independently per point and field with a generator seeded by
// (seed, frame_id):
//   - angular: the direction is rotated by an angle ~ N(0, angular_noise_deg) about a random
//     axis perpendicular to it;
//   - magnitude: the length is multiplied by max(0, 1 + N(0, magnitude_noise));
//   - outliers: with probability outlier_fraction the offset is replaced by a random direction
//     with a length uniform in [0, 2‖o‖];
//   - confidence (`confidence: error`): c = max(1e-3, exp(−½ (e / confidence_scale_deg)²)),
//     e the angle in degrees between the noisy and the true direction, so it falls with the
//     error; `confidence: uniform` gives c = 1 everywhere.
// Background points (label 0, or an object without a model or pose) get zero offsets and zero
// confidence. Requires Observation::gt_labels (a frame with a label map). Thread-safe.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/pipeline/interfaces.h"

namespace posevote::predictors {

class OraclePredictor : public pipeline::FieldPredictor {
 public:
  enum class Confidence { kError, kUniform };
  struct Options {
    double angular_noise_deg = 0.0;
    double magnitude_noise = 0.0;     // relative standard deviation of the length
    double outlier_fraction = 0.0;
    Confidence confidence = Confidence::kError;  // error | uniform
    double confidence_scale_deg = 10.0;
    bool center = true;                // also predict the center field
    bool directions_only = false;      // unit offsets, no magnitude (like a direction-only network)
    int seed = 0;
  };
  static config::OptionsSchema<Options> Schema();

  // kInvalidArgument with Schema()'s message for options it refuses.
  static util::Result<std::unique_ptr<OraclePredictor>> Create(const Options& options);

  util::Result<pipeline::FieldPrediction> Predict(const pipeline::Frame& frame,
                                                  const pipeline::Observation& observation,
                                                  const pipeline::ObjectSet& objects) const override;
  std::vector<std::string> Provides() const override;

 private:
  explicit OraclePredictor(const Options& options) : options_(options) {}
  Options options_;
};

}  // namespace posevote::predictors
