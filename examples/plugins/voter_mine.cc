// The worked example of docs/plugins.md ("Writing a plugin"): a complete plugin library,
// libposevote_mine.so with one voter, voter/mine, built with its manifest like the shipped
// plugins (examples/plugins/CMakeLists.txt) but into a folder of its own
// (<build>/examples/plugins), so that it is not on the default search path. plugin_test
// (ExamplePluginTest) loads it through the real loader and votes with it.
//
// voter/mine, per field, on the usable votes A_j = p_j − o_j (the first max_votes of them when
// max_votes > 0): x0 = their coordinate-wise median, then one kernel-weighted mean about it,
//   x = Σ_j w_j A_j / Σ_j w_j,  w_j = exp(−½‖A_j − x0‖²/h²) (gaussian) or [‖A_j − x0‖ < h] (flat),
// h = bandwidth_m. inlier_counts = #{j : ‖A_j − x0‖ < h}, spread_m = the RMS distance from x to
// those votes. A field with fewer than min_votes usable votes, or whose weights are all 0, is
// kDegenerate (position 0). Needs offsets with their true magnitude. Thread-safety: Vote() is
// const, its scratch is on the stack. Complexity: O(n log n) per field.
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/plugin/abi.h"
#include "posevote/plugin/plugin.h"
#include "posevote/plugin/registry.h"
#include "voting/vote_input.h"

namespace posevote::examples {
namespace {

enum class Kernel { kGaussian, kFlat };
struct MyVoterOptions {
  double bandwidth_m = 0.04;  // the default lives in the struct
  int min_votes = 3;
  int max_votes = 0;                  // 0 = all
  Kernel kernel = Kernel::kGaussian;  // an enum, written as "gaussian" | "flat"
};

config::OptionsSchema<MyVoterOptions> MyVoterSchema() {
  using O = MyVoterOptions;
  config::OptionsSchema<O> s;
  s.Add("bandwidth_m", &O::bandwidth_m).Min(1e-6).Unit("m").Help("kernel bandwidth");
  s.Add("min_votes", &O::min_votes).Min(1).Help("votes a field needs");
  s.Add("max_votes", &O::max_votes).Min(0).Help("votes kept per field; 0 = all");
  s.Add("kernel", &O::kernel)
      .Choices({{"gaussian", Kernel::kGaussian}, {"flat", Kernel::kFlat}})
      .Help("weights about the median: gaussian exp(-r^2/2h^2), flat 1 within h");
  s.Rule("min_votes <= max_votes", {"min_votes", "max_votes"}, [](const O& o) {
    return o.max_votes == 0 || o.min_votes <= o.max_votes
               ? std::string()
               : "min_votes (" + std::to_string(o.min_votes) + ") exceeds max_votes (" + std::to_string(o.max_votes) +
                     ")";
  });
  return s;
}

class MyVoter final : public pipeline::Voter {
 public:
  // The one way to make one: the schema's checks, then the private constructor.
  static util::Result<std::unique_ptr<MyVoter>> Create(const MyVoterOptions& options) {
    PV_RETURN_IF_ERROR(MyVoterSchema().Validate(options, "voter/mine"));
    return std::unique_ptr<MyVoter>(new MyVoter(options));
  }
  util::Result<pipeline::Keypoints> Vote(const pipeline::VoteInput& in) const override;
  std::vector<std::string> Requires() const override { return {"offsets", "offset_magnitude"}; }

 private:
  explicit MyVoter(const MyVoterOptions& o) : options_(o) {}
  MyVoterOptions options_;
};

util::Result<pipeline::Keypoints> MyVoter::Vote(const pipeline::VoteInput& in) const {
  PV_RETURN_IF_ERROR(voting::CheckVoteInput(in, "voter/mine"));
  const int num_fields = in.num_fields();
  pipeline::Keypoints keypoints =
      voting::MakeKeypoints(num_fields, /*with_covariance=*/false, /*with_condition=*/false);
  std::vector<bool> voted(static_cast<std::size_t>(num_fields), false);
  const double h2 = options_.bandwidth_m * options_.bandwidth_m;
  std::vector<Eigen::Vector3d> votes;
  std::vector<double> axis_values;
  for (int f = 0; f < num_fields; ++f) {
    votes.clear();
    for (int i = 0; i < in.num_points(); ++i) {
      if (options_.max_votes > 0 && static_cast<int>(votes.size()) == options_.max_votes) break;
      if (!voting::IsUsableVote(in.points_data(), in.field_offsets(f), in.field_weights(f), i, false)) continue;
      const float* p = in.points_data() + 3 * i;
      const float* o = in.field_offsets(f) + 3 * i;
      votes.emplace_back(double{p[0]} - o[0], double{p[1]} - o[1], double{p[2]} - o[2]);
    }
    if (static_cast<int>(votes.size()) < options_.min_votes) {
      keypoints.field_status[f] = util::Degenerate(voting::FieldMessage(
          f, std::to_string(votes.size()) + " usable votes, need " + std::to_string(options_.min_votes)));
      continue;
    }
    Eigen::Vector3d median;
    for (int d = 0; d < 3; ++d) {
      axis_values.clear();
      for (const Eigen::Vector3d& a : votes) axis_values.push_back(a[d]);
      const auto mid = axis_values.begin() + static_cast<std::ptrdiff_t>(axis_values.size() / 2);
      std::nth_element(axis_values.begin(), mid, axis_values.end());
      median[d] = *mid;  // the upper median for an even count
    }
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double weight = 0;
    int inliers = 0;
    for (const Eigen::Vector3d& a : votes) {
      const double r2 = (a - median).squaredNorm();
      const double w = options_.kernel == Kernel::kGaussian ? std::exp(-0.5 * r2 / h2) : (r2 < h2 ? 1.0 : 0.0);
      sum += w * a;
      weight += w;
      inliers += r2 < h2 ? 1 : 0;
    }
    if (!(weight > 0)) {
      keypoints.field_status[f] = util::Degenerate(voting::FieldMessage(f, "no vote within the kernel of the median"));
      continue;
    }
    const Eigen::Vector3d position = sum / weight;
    double spread2 = 0;
    for (const Eigen::Vector3d& a : votes) {
      if ((a - median).squaredNorm() < h2) spread2 += (a - position).squaredNorm();
    }
    keypoints.positions.row(f) = position.transpose();
    keypoints.inlier_counts[f] = inliers;
    keypoints.spread_m[f] = inliers > 0 ? std::sqrt(spread2 / inliers) : 0.0;
    voted[f] = true;
  }
  return voting::FinishVote(std::move(keypoints), voted, "voter/mine", in.obj_id);
}

util::Status RegisterMyPlugins(plugin::Registry& r) {
  namespace cap = plugin::capability;
  return r.Add(plugin::MakePluginInfo<MyVoter, MyVoterOptions>(
      "voter/mine", "median, then one kernel-weighted mean of the point votes (docs/plugins.md example)",
      MyVoterSchema(), plugin::Capabilities::Of({cap::kOffsets, cap::kOffsetMagnitude}, {cap::kKeypoints})));
}

}  // namespace
}  // namespace posevote::examples

POSEVOTE_PLUGIN_LIBRARY("mine", posevote::examples::RegisterMyPlugins)
