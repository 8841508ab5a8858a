#include "voting/meanshift.h"

#include <algorithm>
#include <cmath>
#include <thread>
#include <utility>

#include "posevote/geometry/meanshift.h"
#include "posevote/plugin/plugin.h"
#include "voting/vote_input.h"

namespace posevote::voting {

namespace {

constexpr double kStopFraction = 1e-3;  // stop when the largest move < kStopFraction·h
constexpr int kMinParallelRows = 128;

// Scratch of one Vote() call, sized once for M points and reused by every field.
struct Scratch {
  explicit Scratch(int num_points) {
    for (int d = 0; d < 3; ++d) {
      votes[d].resize(num_points);
      original[d].resize(num_points);
      modes[d].resize(num_points);
    }
    counts.resize(num_points);
  }
  std::vector<double> votes[3];     // usable votes p − o, camera frame (m)
  std::vector<double> original[3];  // the same relative to their centroid, scaled (kernel units)
  std::vector<double> modes[3];     // C, kernel units
  geometry::MeanShiftClimber climber;
  std::vector<int> counts;  // neighbours within h, per row
};

// Per row i: #{j : ‖x_i − x_j‖² < radius2}, in double.
void CountNeighbours(const std::vector<double>* x, int n, double radius2, int threads, std::vector<int>& counts) {
  const double* px = x[0].data();
  const double* py = x[1].data();
  const double* pz = x[2].data();
#pragma omp parallel for num_threads(threads) schedule(dynamic, 16) if (n >= kMinParallelRows)
  for (int i = 0; i < n; ++i) {
    const double xi = px[i], yi = py[i], zi = pz[i];
    int count = 0;
#pragma omp simd reduction(+ : count)
    for (int j = 0; j < n; ++j) {
      const double dx = px[j] - xi, dy = py[j] - yi, dz = pz[j] - zi;
      count += (dx * dx + dy * dy + dz * dz < radius2) ? 1 : 0;
    }
    counts[i] = count;
  }
}

// What one field's MeanShift gives.
struct FieldMode {
  double position[3] = {0, 0, 0};  // camera frame (m)
  int inliers = 0;
  double spread_m = 0;
  bool voted = false;  // has a position
  util::Status status;
};

struct FieldSettings {
  bool blurring = true;
  double bandwidth_m = 0.04;
  int max_iterations = 300;
  int threads = 1;  // for the rows of this field
};

// The mode of field f of `input` (see the header), with `s` as scratch and settings.threads for
// its rows.
FieldMode ShiftField(const pipeline::VoteInput& input, int f, const FieldSettings& settings, Scratch& s) {
  const int num_points = input.num_points();
  const double scale = geometry::kGaussianScale / settings.bandwidth_m;          // metres → kernel units
  const double h_scaled2 = geometry::kGaussianScale * geometry::kGaussianScale;  // h² in kernel units
  const float* points = input.points_data();
  const float* offsets = input.field_offsets(f);
  const float* weights = input.field_weights(f);
  int n = 0;
  double centroid[3] = {0, 0, 0};
  for (int i = 0; i < num_points; ++i) {
    if (!IsUsableVote(points, offsets, weights, i, /*need_direction=*/false)) continue;
    for (int d = 0; d < 3; ++d) {
      s.votes[d][n] = double{points[3 * i + d]} - double{offsets[3 * i + d]};
      centroid[d] += s.votes[d][n];
    }
    ++n;
  }
  FieldMode result;
  if (n == 0) {
    result.status = util::Degenerate(FieldMessage(f, "no usable votes (all NaN/inf or zero weights)"));
    return result;
  }
  result.voted = true;
  if (n == 1) {
    for (int d = 0; d < 3; ++d) result.position[d] = s.votes[d][0];
    result.inliers = 1;
    result.status = util::Degenerate(FieldMessage(f, "only one usable vote: the mode is that vote"));
    return result;
  }
  for (int d = 0; d < 3; ++d) {
    centroid[d] /= n;
    for (int i = 0; i < n; ++i) {
      s.original[d][i] = (s.votes[d][i] - centroid[d]) * scale;
      s.modes[d][i] = s.original[d][i];
    }
  }
  geometry::MeanShiftClimbOptions climb;
  climb.blurring = settings.blurring;
  climb.stop_fraction = kStopFraction;
  climb.max_iterations = settings.max_iterations;
  climb.threads = settings.threads;
  const double* const original[3] = {s.original[0].data(), s.original[1].data(), s.original[2].data()};
  double* const modes[3] = {s.modes[0].data(), s.modes[1].data(), s.modes[2].data()};
  s.climber.Climb(original, n, modes, n, climb);

  const std::vector<double>* support = settings.blurring ? s.modes : s.original;
  CountNeighbours(support, n, h_scaled2, settings.threads, s.counts);
  const int winner = static_cast<int>(std::max_element(s.counts.begin(), s.counts.begin() + n) - s.counts.begin());
  double mode[3];
  for (int d = 0; d < 3; ++d) mode[d] = centroid[d] + s.modes[d][winner] / scale;
  double sum2 = 0;
  int inliers = 0;
  for (int j = 0; j < n; ++j) {
    double d2 = 0, v2 = 0;
    for (int d = 0; d < 3; ++d) {
      const double e = support[d][j] - support[d][winner];
      d2 += e * e;
      const double r = s.votes[d][j] - mode[d];
      v2 += r * r;
    }
    if (d2 < h_scaled2) {
      ++inliers;
      sum2 += v2;
    }
  }
  for (int d = 0; d < 3; ++d) result.position[d] = mode[d];
  result.inliers = inliers;
  result.spread_m = std::sqrt(sum2 / inliers);
  return result;
}

}  // namespace


config::OptionsSchema<MeanShiftOptions> MeanShiftSchema() {
  config::OptionsSchema<MeanShiftOptions> schema;
  schema.Add("variant", &MeanShiftOptions::variant)
      .Choices({{"blurring", MeanShiftVariant::kBlurring}, {"classic", MeanShiftVariant::kClassic}})
      .Help("blurring: all modes move together (FFB6D); classic: shift against the original votes (PVN3D)");
  schema.Add("bandwidth_m", &MeanShiftOptions::bandwidth_m)
      .Unit("m")
      .Min(1e-6)
      .Help("Gaussian kernel bandwidth h (FFB6D 0.04; PVN3D configs set 0.08)");
  schema.Add("max_iterations", &MeanShiftOptions::max_iterations)
      .Range(1, 100000)
      .Help("updates at most; stops earlier when the largest move is below 1e-3 h");
  schema.Add("threads", &MeanShiftOptions::threads)
      .Range(0, 1024)
      .Help("OpenMP threads for the O(n^2) kernel; 0 = all hardware threads");
  return schema;
}

util::Result<std::unique_ptr<MeanShiftVoter>> MeanShiftVoter::Create(const MeanShiftOptions& options) {
  PV_RETURN_IF_ERROR(MeanShiftSchema().Validate(options, "voter/meanshift"));
  return std::unique_ptr<MeanShiftVoter>(new MeanShiftVoter(options));
}

MeanShiftVoter::MeanShiftVoter(const MeanShiftOptions& options)
    : options_(options) {
  blurring_ = options_.variant == MeanShiftVariant::kBlurring;
  const int hardware = static_cast<int>(std::thread::hardware_concurrency());
  threads_ = options_.threads > 0 ? options_.threads : std::max(hardware, 1);
}

std::vector<std::string> MeanShiftVoter::Requires() const {
  return {std::string(plugin::capability::kOffsets), std::string(plugin::capability::kOffsetMagnitude)};
}

std::vector<std::string> MeanShiftVoter::Provides() const { return {std::string(plugin::capability::kKeypoints)}; }

util::Result<pipeline::Keypoints> MeanShiftVoter::Vote(const pipeline::VoteInput& input) const {
  if (!input.offsets_have_magnitude) {
    return util::FailedPrecondition("voter/meanshift (object " + std::to_string(input.obj_id) +
                                    "): the offsets carry only directions, but MeanShift votes with the points "
                                    "p - o and needs their true magnitude (use voter/wvwv or voter/ransac)");
  }
  PV_RETURN_IF_ERROR(CheckVoteInput(input, "voter/meanshift"));
  const int num_points = input.num_points();
  const int num_fields = input.num_fields();
  FieldSettings settings;
  settings.blurring = blurring_;
  settings.bandwidth_m = options_.bandwidth_m;
  settings.max_iterations = options_.max_iterations;
  settings.threads = threads_;
  std::vector<FieldMode> modes(num_fields);
  // Fields are independent: with several, each thread takes whole fields (one barrier per
  // object, not one per iteration); a single field splits its rows over the threads instead.
  const int field_threads = std::min(threads_, num_fields);
  if (field_threads > 1) {
    FieldSettings one_thread = settings;
    one_thread.threads = 1;
#pragma omp parallel num_threads(field_threads)
    {
      Scratch s(num_points);
#pragma omp for schedule(dynamic, 1)
      for (int f = 0; f < num_fields; ++f) modes[f] = ShiftField(input, f, one_thread, s);
    }
  } else {
    Scratch s(num_points);
    for (int f = 0; f < num_fields; ++f) modes[f] = ShiftField(input, f, settings, s);
  }
  pipeline::Keypoints keypoints = MakeKeypoints(num_fields, /*with_covariance=*/false, /*with_condition=*/false);
  std::vector<bool> voted(num_fields, false);
  for (int f = 0; f < num_fields; ++f) {
    for (int d = 0; d < 3; ++d) keypoints.positions(f, d) = modes[f].position[d];
    keypoints.inlier_counts[f] = modes[f].inliers;
    keypoints.spread_m[f] = modes[f].spread_m;
    keypoints.field_status[f] = modes[f].status;
    voted[f] = modes[f].voted;
  }
  return FinishVote(std::move(keypoints), voted, "voter/meanshift", input.obj_id);
}

}  // namespace posevote::voting
