#include "voting/wvwv.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <functional>
#include <utility>

#include "posevote/plugin/plugin.h"
#include "voting/vote_input.h"

namespace posevote::voting {

config::OptionsSchema<WvwvOptions> WvwvSchema() {
  config::OptionsSchema<WvwvRobustOptions> robust;
  robust.Add("loss", &WvwvRobustOptions::loss)
      .Choices({{"none", RobustLoss::kNone}, {"huber", RobustLoss::kHuber}, {"cauchy", RobustLoss::kCauchy}})
      .Help("robust loss on the point-to-line distance; none = plain weighted least squares");
  robust.Add("scale_m", &WvwvRobustOptions::scale_m)
      .Unit("m")
      .Min(1e-9)
      .Help("scale s of the loss: distances above s are down-weighted");
  robust.Add("iterations", &WvwvRobustOptions::iterations)
      .Range(1, 1000)
      .Help("IRLS reweightings at most (one pass over the votes each); stops early when converged");
  config::OptionsSchema<WvwvOptions> schema;
  schema.Add("top_k", &WvwvOptions::top_k)
      .Min(0)
      .Help("votes kept per keypoint, most confident first (80 in the DFTr code); 0 = all");
  schema.AddNested("robust", &WvwvOptions::robust, robust)
      .Help("iteratively reweighted least squares against outlier vectors");
  return schema;
}

util::Result<std::unique_ptr<WvwvVoter>> WvwvVoter::Create(const WvwvOptions& options) {
  PV_RETURN_IF_ERROR(WvwvSchema().Validate(options, "voter/wvwv"));
  return std::unique_ptr<WvwvVoter>(new WvwvVoter(options));
}

WvwvVoter::WvwvVoter(const WvwvOptions& options) : options_(options) {
  robust_.loss = options_.robust.loss;
  robust_.scale_m = options_.robust.scale_m;
  robust_.iterations = options_.robust.iterations;
}

std::vector<std::string> WvwvVoter::Requires() const { return {std::string(plugin::capability::kOffsets)}; }

std::vector<std::string> WvwvVoter::Provides() const {
  return {std::string(plugin::capability::kKeypoints), std::string(plugin::capability::kKeypointCovariance)};
}

util::Result<pipeline::Keypoints> WvwvVoter::Vote(const pipeline::VoteInput& input) const {
  PV_RETURN_IF_ERROR(CheckVoteInput(input, "voter/wvwv"));
  const int num_points = input.num_points();
  const int num_fields = input.num_fields();
  pipeline::Keypoints keypoints = MakeKeypoints(num_fields, /*with_covariance=*/true, /*with_condition=*/true);
  std::vector<bool> voted(num_fields, false);
  const Eigen::Vector3d origin = FiniteCentroid(input.points_data(), num_points);
  const auto store = [&](const LineSolution& solution, int f) {
    if (solution.count == 0) {
      keypoints.field_status[f] = util::Degenerate(FieldMessage(f, solution.status.message()));
      return;
    }
    StoreLineSolution(solution, f, keypoints);
    voted[f] = true;
  };
  if (options_.top_k == 0 || num_points <= options_.top_k) {
    const std::vector<LineSolution> solutions =
        VoteAllLines(input, origin, robust_);
    for (int f = 0; f < num_fields; ++f) store(solutions[f], f);
    return FinishVote(std::move(keypoints), voted, "voter/wvwv", input.obj_id);
  }
  // Top-k with nth_element on 64-bit keys (weight bits, then the inverted index: a larger key is
  // more confident, ties go to the lower index; positive floats order like their bits) in a
  // buffer sized once per call. A cheap pre-filter keeps that buffer short: a lower bound t on
  // the k-th largest weight, taken from a strided sample at twice the expected rank, so that
  // only votes with weight ≥ t are checked for usability and ranked. It changes nothing but
  // speed: when fewer than k usable votes pass it, the field is redone with t = 0.
  constexpr int kSample = 128;
  std::vector<std::uint64_t> candidates(num_points);
  std::vector<int> chosen(options_.top_k);
  const std::greater<std::uint64_t> more_confident;
  for (int f = 0; f < num_fields; ++f) {
    const LineField field = MakeLineField(input.points_data(), input.field_offsets(f), input.field_weights(f), origin);
    float bound = 0.0f;
    if (field.weights != nullptr) {
      float sample[kSample];
      int sampled = 0;
      const int stride = std::max(1, num_points / kSample);
      for (int i = 0; i < num_points && sampled < kSample; i += stride) {
        if (field.weights[i] > 0.0f) sample[sampled++] = field.weights[i];  // NaN is not > 0
      }
      const int rank = static_cast<int>(2.0 * sampled * options_.top_k / num_points);
      if (rank < sampled) {
        std::nth_element(sample, sample + rank, sample + sampled, std::greater<float>());
        bound = sample[rank];
      }
    }
    int n = 0;
    for (float threshold : {bound, 0.0f}) {
      n = 0;
      for (int i = 0; i < num_points; ++i) {
        const float weight = field.weights == nullptr ? 1.0f : field.weights[i];
        if (!(weight >= threshold)) continue;
        if (!IsUsableVote(field.points, field.offsets, field.weights, i, /*need_direction=*/true)) continue;
        candidates[n++] =
            (std::uint64_t{std::bit_cast<std::uint32_t>(weight)} << 32) | (0xFFFFFFFFu - static_cast<std::uint32_t>(i));
        if (field.weights == nullptr && n == options_.top_k) break;  // all weights 1: the first k usable
      }
      if (n >= options_.top_k || threshold == 0.0f) break;
    }
    if (n > options_.top_k) {
      std::nth_element(candidates.begin(), candidates.begin() + options_.top_k, candidates.begin() + n, more_confident);
      n = options_.top_k;
    }
    for (int k = 0; k < n; ++k) chosen[k] = static_cast<int>(0xFFFFFFFFu - static_cast<std::uint32_t>(candidates[k]));
    // Sum in index order, so that the result does not depend on nth_element's arrangement.
    std::sort(chosen.begin(), chosen.begin() + n);
    store(VoteLines(field, chosen.data(), n, robust_), f);
  }
  return FinishVote(std::move(keypoints), voted, "voter/wvwv", input.obj_id);
}

}  // namespace posevote::voting
