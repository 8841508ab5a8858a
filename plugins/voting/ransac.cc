#include "voting/ransac.h"

#include <cmath>
#include <random>
#include <utility>

#include "posevote/plugin/plugin.h"
#include "posevote/util/cpu.h"
#include "voting/line_solver.h"
#include "voting/vote_input.h"

namespace posevote::voting {

using util::ActiveSimdLevel;
using util::SimdLevel;

namespace {

// The usable votes of one field as structure-of-arrays, relative to the origin.
struct Lines {
  explicit Lines(int capacity) : index(capacity) {
    for (int d = 0; d < 3; ++d) {
      p[d].resize(capacity);
      v[d].resize(capacity);
    }
  }
  std::vector<double> p[3];  // points − origin (m)
  std::vector<double> v[3];  // unit directions
  std::vector<int> index;    // the vote's row in the VoteInput
  int n = 0;
};

// The midpoint of the common perpendicular of lines i and j; false when they are near-parallel.
bool PairHypothesis(const Lines& lines, int i, int j, double h[3]) {
  double b = 0, dv = 0, ev = 0;
  for (int d = 0; d < 3; ++d) {
    const double w0 = lines.p[d][i] - lines.p[d][j];
    b += lines.v[d][i] * lines.v[d][j];
    dv += lines.v[d][i] * w0;
    ev += lines.v[d][j] * w0;
  }
  const double denominator = 1.0 - b * b;
  if (!(denominator >= kRansacParallelSin2)) return false;
  const double si = (b * ev - dv) / denominator;
  const double tj = (ev - b * dv) / denominator;
  for (int d = 0; d < 3; ++d) {
    h[d] = 0.5 * ((lines.p[d][i] + si * lines.v[d][i]) + (lines.p[d][j] + tj * lines.v[d][j]));
  }
  return true;
}

// A vote at p with direction v supports hypothesis h when cos∠(p − h, v) > cos_min, i.e.
// (p − h)·v > 0 and ((p − h)·v)² > cos_min²‖p − h‖² (no square root, no division).
inline bool Supports(double px, double py, double pz, double vx, double vy, double vz, const double h[3],
                     double cos_min2) {
  const double dx = px - h[0], dy = py - h[1], dz = pz - h[2];
  const double dot = dx * vx + dy * vy + dz * vz;
  return (dot > 0.0) & (dot * dot > cos_min2 * (dx * dx + dy * dy + dz * dz));
}

inline int CountInliersBody(const Lines& lines, const double h[3], double cos_min2) {
  const double* px = lines.p[0].data();
  const double* py = lines.p[1].data();
  const double* pz = lines.p[2].data();
  const double* vx = lines.v[0].data();
  const double* vy = lines.v[1].data();
  const double* vz = lines.v[2].data();
  int count = 0;
#pragma omp simd reduction(+ : count)
  for (int k = 0; k < lines.n; ++k) count += Supports(px[k], py[k], pz[k], vx[k], vy[k], vz[k], h, cos_min2) ? 1 : 0;
  return count;
}

// One build per instruction set (posevote/util/cpu.h): the loop vectorises to the width of the target.
__attribute__((flatten)) int CountInliersBaseline(const Lines& lines, const double h[3], double cos_min2) {
  return CountInliersBody(lines, h, cos_min2);
}
__attribute__((target("avx2,fma"), flatten)) int CountInliersAvx2(const Lines& lines, const double h[3],
                                                                  double cos_min2) {
  return CountInliersBody(lines, h, cos_min2);
}

int CountInliers(const Lines& lines, const double h[3], double cos_min2) {
  return ActiveSimdLevel() >= SimdLevel::kAvx2 ? CountInliersAvx2(lines, h, cos_min2)
                                               : CountInliersBaseline(lines, h, cos_min2);
}

}  // namespace


config::OptionsSchema<RansacOptions> RansacSchema() {
  config::OptionsSchema<RansacOptions> schema;
  schema.Add("hypotheses", &RansacOptions::hypotheses)
      .Range(1, 1000000)
      .Help("hypotheses per round, each from a random pair of vote lines (PVNet 128)");
  schema.Add("inlier_cos", &RansacOptions::inlier_cos)
      .Range(0.0, 0.999999)
      .Help("a vote supports a hypothesis h when cos(angle(p - h, offset)) exceeds this (PVNet 0.99)");
  schema.Add("confidence", &RansacOptions::confidence)
      .Range(1e-6, 0.999999)
      .Help("stop once 1 - (1 - r^2)^H exceeds it, r the best inlier ratio, H the hypotheses drawn");
  schema.Add("max_rounds", &RansacOptions::max_rounds).Range(1, 100000).Help("rounds at most (PVNet 20)");
  schema.Add("seed", &RansacOptions::seed).Help("std::mt19937 seed, combined with the field index");
  return schema;
}

util::Result<std::unique_ptr<RansacVoter>> RansacVoter::Create(const RansacOptions& options) {
  PV_RETURN_IF_ERROR(RansacSchema().Validate(options, "voter/ransac"));
  return std::unique_ptr<RansacVoter>(new RansacVoter(options));
}

RansacVoter::RansacVoter(const RansacOptions& options) : options_(options) {}

std::vector<std::string> RansacVoter::Requires() const { return {std::string(plugin::capability::kOffsets)}; }

std::vector<std::string> RansacVoter::Provides() const {
  return {std::string(plugin::capability::kKeypoints), std::string(plugin::capability::kKeypointCovariance)};
}

util::Result<pipeline::Keypoints> RansacVoter::Vote(const pipeline::VoteInput& input) const {
  PV_RETURN_IF_ERROR(CheckVoteInput(input, "voter/ransac"));
  const int num_points = input.num_points();
  const int num_fields = input.num_fields();
  pipeline::Keypoints keypoints = MakeKeypoints(num_fields, /*with_covariance=*/true, /*with_condition=*/true);
  std::vector<bool> voted(num_fields, false);
  const Eigen::Vector3d origin = FiniteCentroid(input.points_data(), num_points);
  const float* points = input.points_data();
  Lines lines(num_points);
  std::vector<int> inliers(num_points);
  const RobustSettings plain;
  const double cos_min2 = options_.inlier_cos * options_.inlier_cos;

  for (int f = 0; f < num_fields; ++f) {
    const LineField field = MakeLineField(points, input.field_offsets(f), input.field_weights(f), origin);
    lines.n = 0;
    for (int i = 0; i < num_points; ++i) {
      if (!IsUsableVote(points, field.offsets, field.weights, i, /*need_direction=*/true)) continue;
      const double o[3] = {field.offsets[3 * i], field.offsets[3 * i + 1], field.offsets[3 * i + 2]};
      const double norm = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
      for (int d = 0; d < 3; ++d) {
        lines.p[d][lines.n] = double{points[3 * i + d]} - origin(d);
        lines.v[d][lines.n] = o[d] / norm;
      }
      lines.index[lines.n++] = i;
    }
    if (lines.n == 0) {
      keypoints.field_status[f] =
          util::Degenerate(FieldMessage(f, "no usable votes (all NaN/inf, zero offsets or zero weights)"));
      continue;
    }

    std::seed_seq seeds{static_cast<std::uint32_t>(options_.seed), static_cast<std::uint32_t>(f)};
    std::mt19937 generator(seeds);
    int best_count = 0;
    double best[3] = {0, 0, 0};
    long long drawn = 0;
    if (lines.n >= 2) {
      std::uniform_int_distribution<int> first(0, lines.n - 1), second(0, lines.n - 2);
      for (int round = 0; round < options_.max_rounds; ++round) {
        for (int k = 0; k < options_.hypotheses; ++k) {
          const int i = first(generator);
          int j = second(generator);
          if (j >= i) ++j;
          ++drawn;
          double h[3];
          if (!PairHypothesis(lines, i, j, h)) continue;
          const int count = CountInliers(lines, h, cos_min2);
          if (count > best_count) {
            best_count = count;
            for (int d = 0; d < 3; ++d) best[d] = h[d];
          }
        }
        const double ratio = static_cast<double>(best_count) / lines.n;
        if (best_count > 0 && 1.0 - std::pow(1.0 - ratio * ratio, static_cast<double>(drawn)) > options_.confidence) {
          break;
        }
      }
    }

    LineSolution solution;
    if (best_count >= 2) {
      int n = 0;
      for (int k = 0; k < lines.n; ++k) {
        if (Supports(lines.p[0][k], lines.p[1][k], lines.p[2][k], lines.v[0][k], lines.v[1][k], lines.v[2][k], best,
                     cos_min2)) {
          inliers[n++] = lines.index[k];
        }
      }
      solution = VoteLines(field, inliers.data(), n, plain);
      solution.inliers = best_count;
      StoreLineSolution(solution, f, keypoints);
    } else {
      solution = VoteLines(field, lines.index.data(), lines.n, plain);
      StoreLineSolution(solution, f, keypoints);
      const std::string why = lines.n < 2 ? "fewer than 2 usable votes for a pair hypothesis"
                                          : "no hypothesis with 2 or more inliers (near-parallel pairs)";
      keypoints.field_status[f] = util::Degenerate(
          FieldMessage(f, why + "; refit over all usable votes" +
                              (solution.status.ok() ? std::string() : ": " + solution.status.message())));
    }
    voted[f] = true;
  }
  return FinishVote(std::move(keypoints), voted, "voter/ransac", input.obj_id);
}

}  // namespace posevote::voting
