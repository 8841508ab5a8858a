// The inner loop of MeanShift [FFB6D, PVN3D]: Gaussian-weighted sums over all data points, for
// a range of query points.
//
// Standalone on purpose: raw float arrays, no Eigen types, so that it can be compiled for two
// instruction sets (baseline x86-64 and AVX2+FMA via a function target attribute, chosen at
// run time) without touching the Eigen ABI that Debian's PCL and Ceres are built with.
//
// Coordinates are pre-scaled by kGaussianScale/h, so that the Gaussian kernel weight
//   w = exp(−½‖d − q‖²/h²) = 2^(−‖d' − q'‖²)          (d' = d·kGaussianScale/h)
// is one base-2 exponential of the negated squared distance. The kernel's normalisation constant
// 1/(h√(2π)) of the reference cancels in every weighted mean and is left out.
//
// Accuracy (single precision, by design): 2^t by range reduction and a degree-6 polynomial
// (relative error < 2e-7 on the weights); weights below 2^−126 are exactly 0; the per-lane float
// partial sums cover 256 data points and are then added in double. Thread-safety: pure function.
// Complexity: O(num_queries · num_data).
#pragma once

namespace posevote::voting {

// sqrt(½·log2 e): exp(−½ r²) = 2^(−(kGaussianScale·r)²).
inline constexpr double kGaussianScale = 0.8493218002880191;
// Data arrays are padded to a multiple of kShiftLanes with this coordinate (scaled units): its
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

}  // namespace posevote::voting
