#include "voting/meanshift.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <thread>
#include <utility>

#include "posevote/plugin/plugin.h"
#include "voting/meanshift_kernel.h"
#include "voting/vote_input.h"

namespace posevote::voting {

namespace {

constexpr double kStopFraction = 1e-3;            // stop when the largest move < kStopFraction·h
constexpr long long kMinParallelPairs = 1 << 17;  // below this many kernel pairs one thread is faster
constexpr int kMinParallelRows = 128;
// A classic mode whose single-precision weight sum is below this (all its weights underflowed)
// is recomputed in double.
constexpr double kMinFloatWeightSum = 0x1p-100;

int Padded(int n) { return (n + kShiftLanes - 1) / kShiftLanes * kShiftLanes; }

// Modes whose single-precision coordinates are bit-identical: the kernel sees them as one point,
// so it evaluates each such group once (as a query) and weighs it by its size (as data). This
// changes nothing but the order of float additions; blurring MeanShift collapses each cluster
// onto one float point within a few iterations, after which an iteration costs (groups)² rather
// than n². Rebuilt every iteration from the current modes.
class FloatGroups {
 public:
  explicit FloatGroups(int capacity) : group_of(capacity), multiplicity(Padded(capacity)) {
    int size = 16;
    while (size < 2 * capacity) size *= 2;
    table_.resize(size);
    mask_ = static_cast<unsigned>(size - 1);
    for (auto& u : unique) u.resize(Padded(capacity));
  }

  // Groups rows 0..n of `coords` (kernel units) by their float values; returns the number of
  // groups. unique/multiplicity are padded to a multiple of kShiftLanes (weight-0 padding).
  int Build(const std::vector<double>* coords, int n) {
    std::fill(table_.begin(), table_.end(), -1);
    int groups = 0;
    for (int i = 0; i < n; ++i) {
      const float x = static_cast<float>(coords[0][i]), y = static_cast<float>(coords[1][i]),
                  z = static_cast<float>(coords[2][i]);
      const std::uint32_t bx = std::bit_cast<std::uint32_t>(x), by = std::bit_cast<std::uint32_t>(y),
                          bz = std::bit_cast<std::uint32_t>(z);
      std::uint32_t slot = (bx * 0x9E3779B1u ^ by * 0x85EBCA77u ^ bz * 0xC2B2AE3Du) & mask_;
      int g;
      while (true) {
        g = table_[slot];
        if (g < 0) {
          g = table_[slot] = groups++;
          unique[0][g] = x;
          unique[1][g] = y;
          unique[2][g] = z;
          multiplicity[g] = 0.0f;
          break;
        }
        if (std::bit_cast<std::uint32_t>(unique[0][g]) == bx && std::bit_cast<std::uint32_t>(unique[1][g]) == by &&
            std::bit_cast<std::uint32_t>(unique[2][g]) == bz) {
          break;
        }
        slot = (slot + 1) & mask_;
      }
      multiplicity[g] += 1.0f;
      group_of[i] = g;
    }
    for (int g = groups; g < Padded(groups); ++g) {
      for (auto& u : unique) u[g] = kShiftPadCoordinate;
      multiplicity[g] = 0.0f;
    }
    return groups;
  }

  std::vector<float> unique[3];     // one point per group (kernel units), padded
  std::vector<int> group_of;        // group of each row
  std::vector<float> multiplicity;  // rows per group, padded with 0

 private:
  std::vector<int> table_;  // open addressing: group id or −1
  unsigned mask_ = 0;
};

// Scratch of one Vote() call, sized once for M points and reused by every field.
struct Scratch {
  explicit Scratch(int num_points) : groups(num_points) {
    for (int d = 0; d < 3; ++d) {
      votes[d].resize(num_points);
      original[d].resize(num_points);
      modes[d].resize(num_points);
      data[d].resize(Padded(num_points));
    }
    shifts.resize(4 * static_cast<size_t>(num_points));
    counts.resize(num_points);
  }
  std::vector<double> votes[3];     // usable votes p − o, camera frame (m)
  std::vector<double> original[3];  // the same relative to their centroid, scaled (kernel units)
  std::vector<double> modes[3];     // C, kernel units
  std::vector<float> data[3];       // classic: A in single precision, padded
  FloatGroups groups;               // the float groups of C
  std::vector<double> shifts;       // 4 per group: Σw, then the shift
  std::vector<int> counts;          // neighbours within h, per row
};

// The shift of query q against data (kernel units) in double, for rows whose float weights
// all underflowed. Returns false when even the double weights are all 0.
bool ExactShift(const double q[3], const std::vector<double>* data, int n, double shift[3]) {
  double sw = 0, s[3] = {0, 0, 0};
  for (int j = 0; j < n; ++j) {
    const double e[3] = {data[0][j] - q[0], data[1][j] - q[1], data[2][j] - q[2]};
    const double w = std::exp2(-(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]));
    sw += w;
    for (int d = 0; d < 3; ++d) s[d] += w * e[d];
  }
  if (!(sw > 0.0)) return false;
  for (int d = 0; d < 3; ++d) shift[d] = s[d] / sw;
  return true;
}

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
  const double scale = kGaussianScale / settings.bandwidth_m;  // metres → kernel units
  const double h_scaled2 = kGaussianScale * kGaussianScale;    // h² in kernel units
  const double stop2 = (kStopFraction * kGaussianScale) * (kStopFraction * kGaussianScale);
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
  if (!settings.blurring) {
    for (int d = 0; d < 3; ++d) {
      for (int i = 0; i < n; ++i) s.data[d][i] = static_cast<float>(s.original[d][i]);
      std::fill(s.data[d].begin() + n, s.data[d].begin() + Padded(n), kShiftPadCoordinate);
    }
  }

  for (int iteration = 0; iteration < settings.max_iterations; ++iteration) {
    const int groups = s.groups.Build(s.modes, n);
    const std::vector<float>* query = s.groups.unique;
    // Blurring shifts against the modes themselves (their groups, weighted by size); classic
    // against the fixed original votes.
    const std::vector<float>* data = settings.blurring ? s.groups.unique : s.data;
    const float* multiplicity = settings.blurring ? s.groups.multiplicity.data() : nullptr;
    const int num_data = settings.blurring ? Padded(groups) : Padded(n);
    const bool parallel = static_cast<long long>(groups) * num_data >= kMinParallelPairs;
#pragma omp parallel for num_threads(settings.threads) schedule(dynamic, 16) if (parallel)
    for (int g = 0; g < groups; ++g) {
      double* sums = &s.shifts[4 * static_cast<size_t>(g)];
      GaussianShiftSums(&query[0][g], &query[1][g], &query[2][g], 1, data[0].data(), data[1].data(), data[2].data(),
                        multiplicity, num_data, sums);
      if (sums[0] >= kMinFloatWeightSum) {
        for (int d = 1; d <= 3; ++d) sums[d] /= sums[0];
      } else {
        const double q[3] = {query[0][g], query[1][g], query[2][g]};
        double shift[3] = {0, 0, 0};
        if (!ExactShift(q, settings.blurring ? s.modes : s.original, n, shift)) shift[0] = shift[1] = shift[2] = 0.0;
        for (int d = 0; d < 3; ++d) sums[d + 1] = shift[d];
      }
    }
    double max_move2 = 0;
    for (int g = 0; g < groups; ++g) {
      const double* shift = &s.shifts[4 * static_cast<size_t>(g) + 1];
      max_move2 = std::max(max_move2, shift[0] * shift[0] + shift[1] * shift[1] + shift[2] * shift[2]);
    }
    for (int i = 0; i < n; ++i) {
      const double* shift = &s.shifts[4 * static_cast<size_t>(s.groups.group_of[i]) + 1];
      for (int d = 0; d < 3; ++d) s.modes[d][i] += shift[d];
    }
    if (max_move2 < stop2) break;
  }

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
