// Gaussian mean shift [Comaniciu & Meer, PAMI 2002]: the one climb of posevote's two MeanShift
// users, the voter voter/meanshift (plugins/voting/meanshift.h: blurring [FFB6D] and classic
// [PVN3D] on the point votes) and the instance clustering pipeline::ClusterCenters (seeds
// climbing the density of the center votes, pipeline/instances.h), and its inner loop, the
// Gaussian-weighted sums.
//
// Kernel units. Coordinates are given relative to a fixed point c near the data (the centroid
// keeps single precision accurate) and pre-scaled by kGaussianScale/h, x' = (x − c)·kGaussianScale/h,
// so that the Gaussian kernel weight
//   w = exp(−½‖d − q‖²/h²) = 2^(−‖d' − q'‖²)
// is one base-2 exponential of the negated squared distance; h in these units is kGaussianScale.
// The kernel's normalisation constant 1/(h√(2π)) of the references cancels in every weighted mean
// and is left out.
//
// GaussianShiftSums is standalone on purpose: raw float arrays, no Eigen types, so that it is
// compiled for two instruction sets (baseline x86-64 and AVX2+FMA via a function target
// attribute, chosen at run time by util/cpu.h) without touching the Eigen ABI that Debian's PCL
// and Ceres are built with. Accuracy (single precision, by design): 2^t by range reduction and a
// degree-6 polynomial (relative error < 2e-7 on the weights); weights below 2^−126 are exactly 0;
// the per-lane float partial sums cover 256 data points and are then added in double.
// Thread-safety: pure function. Complexity: O(num_queries · num_data).
#pragma once

#include <vector>

namespace posevote::geometry {

// sqrt(½·log2 e): exp(−½ r²) = 2^(−(kGaussianScale·r)²).
inline constexpr double kGaussianScale = 0.8493218002880191;
// Data arrays are padded to a multiple of kShiftLanes with this coordinate (kernel units): its
// weight to any real point underflows to exactly 0.
inline constexpr int kShiftLanes = 8;
inline constexpr float kShiftPadCoordinate = 1e6f;

// For each query k in [0, num_queries):
//   out[4k]        = Σ_j m_j w_kj
//   out[4k + 1..3] = Σ_j m_j w_kj (d_j − q_k)
// over the num_data data points (a multiple of kShiftLanes, padded as above), with
// w_kj = 2^(−‖d_j − q_k‖²) and multiplicities m_j (null: all 1).
void GaussianShiftSums(const float* query_x, const float* query_y, const float* query_z, int num_queries,
                       const float* data_x, const float* data_y, const float* data_z, const float* multiplicity,
                       int num_data, double* out);

struct MeanShiftClimbOptions {
  // false (classic [PVN3D], ClusterCenters): each mode x climbs the density of the fixed data,
  //   x ← x + Σ_j w(x, d_j)(d_j − x) / Σ_j w(x, d_j).
  // true (blurring [FFB6D]): the data are the modes themselves; all move at once.
  bool blurring = false;
  // false: every mode is updated until the first update whose largest move is below the stop
  //   (the references' rule, all modes together). true (classic only): each mode stops after its
  //   own first move below it.
  bool stop_each = false;
  double stop_fraction = 1e-3;  // the stop: a move below stop_fraction · h
  int max_iterations = 300;     // updates at most
  int threads = 1;              // for the modes of one update, once it has ≥ 2^17 kernel pairs
};

// The climb, with its scratch: one per thread (Climb is not reentrant), reused across calls.
//
// Each update evaluates the kernel in single precision on the modes' float coordinates, with
// double accumulation, which keeps modes within ~1e-8·h of a double evaluation; the modes
// themselves are double. Modes whose float coordinates are identical are evaluated once and, as
// blurring data, weighted by their number — the kernel could not tell them apart anyway, so this
// reorders float additions and nothing else (blurring collapses each cluster onto one float
// point within a few updates, after which an update costs (clusters + stragglers)² instead of
// n²). A mode whose float weights all underflow (sum below 2^−100) is updated in double; one with
// no support at all in double stays put (and, with stop_each, stops). Results do not depend on
// the thread count. Complexity: O(updates · modes · data).
class MeanShiftClimber {
 public:
  // modes[d][0..num_modes) in kernel units, climbed in place; data[d][0..num_data) in the same
  // units (ignored when blurring: the modes are the data). Returns the number of updates run.
  int Climb(const double* const data[3], int num_data, double* const modes[3], int num_modes,
            const MeanShiftClimbOptions& options);

 private:
  // Groups the modes `rows[0..n)` by their float coordinates (into unique_, multiplicity_,
  // group_of_); returns the number of groups.
  int Group(double* const modes[3], const int* rows, int n);

  std::vector<float> data_[3];       // classic: the data in single precision, padded
  std::vector<float> unique_[3];     // one point per group, padded
  std::vector<float> multiplicity_;  // rows per group, padded with 0
  std::vector<int> group_of_;        // group of each active row
  std::vector<int> table_;           // open addressing: group id or −1
  std::vector<double> shifts_;       // 4 per group: Σw, then the shift
  std::vector<int> active_;          // the rows still climbing
};

}  // namespace posevote::geometry
