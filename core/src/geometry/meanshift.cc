#include "posevote/geometry/meanshift.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>

#include "posevote/util/cpu.h"
#include "posevote/util/parallel_for.h"

namespace posevote::geometry {

namespace {

// GCC vector extensions: 8 floats. Under the AVX2 entry point this is one ymm register; in the
// baseline build GCC splits each operation into two SSE halves.
typedef float Float8 __attribute__((vector_size(32)));
typedef int Int8 __attribute__((vector_size(32)));

constexpr int kSumBlock = 256;  // data points per float partial sum

// Vectors go in and out by reference: passing them by value would change with the ISA (-Wpsabi).
[[gnu::always_inline]] inline void Load8(const float* p, Float8& v) { __builtin_memcpy(&v, p, sizeof(v)); }

// w = 2^t for t ≤ 0, in place:
// t = n + f with n = round(t) and |f| ≤ ½; 2^f by the degree-6 minimax polynomial of Cephes'
// exp2f (relative error ≈ 1.7e-7); 2^n from the exponent bits. t is clamped at −127, where the
// exponent field is 0, so that 2^n — and the weight — is exactly 0 below 2^−126.
[[gnu::always_inline]] inline void Exp2NonPositive(Float8& t) {
  const Float8 lowest = Float8{} - 127.0f;
  t = t < lowest ? lowest : t;
  const Float8 round_magic = Float8{} + 12582912.0f;  // 1.5·2^23: adding it rounds to an integer
  const Float8 n = (t + round_magic) - round_magic;
  const Float8 f = t - n;
  Float8 p = f * 1.535336188319500e-4f + 1.339887440266574e-3f;
  p = p * f + 9.618437357674640e-3f;
  p = p * f + 5.550332471162809e-2f;
  p = p * f + 2.402264791363012e-1f;
  p = p * f + 6.931472028550421e-1f;
  p = p * f + 1.0f;
  const Int8 exponent = (__builtin_convertvector(n, Int8) + 127) << 23;
  Float8 two_to_n;
  __builtin_memcpy(&two_to_n, &exponent, sizeof(two_to_n));
  t = p * two_to_n;
}

[[gnu::always_inline]] inline double HorizontalSum(const Float8& v) {
  double s = 0;
  for (int l = 0; l < kShiftLanes; ++l) s += v[l];
  return s;
}

template <bool kMultiplicity>
[[gnu::always_inline]] inline void ShiftSumsBody(const float* qx, const float* qy, const float* qz, int num_queries,
                                                 const float* dx, const float* dy, const float* dz, const float* mult,
                                                 int num_data, double* out) {
  for (int k = 0; k < num_queries; ++k) {
    const Float8 x = Float8{} + qx[k], y = Float8{} + qy[k], z = Float8{} + qz[k];
    double sw = 0, sx = 0, sy = 0, sz = 0;
    for (int begin = 0; begin < num_data; begin += kSumBlock) {
      const int end = std::min(begin + kSumBlock, num_data);
      Float8 aw{}, ax{}, ay{}, az{};
      for (int j = begin; j < end; j += kShiftLanes) {
        Float8 ex, ey, ez;
        Load8(dx + j, ex);
        Load8(dy + j, ey);
        Load8(dz + j, ez);
        ex -= x;
        ey -= y;
        ez -= z;
        Float8 w = -(ex * ex + ey * ey + ez * ez);
        Exp2NonPositive(w);
        if constexpr (kMultiplicity) {
          Float8 m;
          Load8(mult + j, m);
          w *= m;
        }
        aw += w;
        ax += w * ex;
        ay += w * ey;
        az += w * ez;
      }
      sw += HorizontalSum(aw);
      sx += HorizontalSum(ax);
      sy += HorizontalSum(ay);
      sz += HorizontalSum(az);
    }
    out[4 * k] = sw;
    out[4 * k + 1] = sx;
    out[4 * k + 2] = sy;
    out[4 * k + 3] = sz;
  }
}

template <bool kMultiplicity>
void ShiftSumsBaseline(const float* qx, const float* qy, const float* qz, int nq, const float* dx, const float* dy,
                       const float* dz, const float* mult, int nd, double* out) {
  ShiftSumsBody<kMultiplicity>(qx, qy, qz, nq, dx, dy, dz, mult, nd, out);
}

template <bool kMultiplicity>
__attribute__((target("avx2,fma"))) void ShiftSumsAvx2(const float* qx, const float* qy, const float* qz, int nq,
                                                       const float* dx, const float* dy, const float* dz,
                                                       const float* mult, int nd, double* out) {
  ShiftSumsBody<kMultiplicity>(qx, qy, qz, nq, dx, dy, dz, mult, nd, out);
}

}  // namespace

void GaussianShiftSums(const float* query_x, const float* query_y, const float* query_z, int num_queries,
                       const float* data_x, const float* data_y, const float* data_z, const float* multiplicity,
                       int num_data, double* out) {
  const bool avx2 = util::ActiveSimdLevel() >= util::SimdLevel::kAvx2;
  if (multiplicity != nullptr) {
    (avx2 ? &ShiftSumsAvx2<true> : &ShiftSumsBaseline<true>)(query_x, query_y, query_z, num_queries, data_x, data_y,
                                                             data_z, multiplicity, num_data, out);
  } else {
    (avx2 ? &ShiftSumsAvx2<false> : &ShiftSumsBaseline<false>)(query_x, query_y, query_z, num_queries, data_x, data_y,
                                                               data_z, nullptr, num_data, out);
  }
}

namespace {

constexpr long long kMinParallelPairs = 1 << 17;  // below this many kernel pairs one thread is faster
// A mode whose single-precision weight sum is below this (all its weights underflowed) is
// updated in double.
constexpr double kMinFloatWeightSum = 0x1p-100;

int Padded(int n) { return (n + kShiftLanes - 1) / kShiftLanes * kShiftLanes; }

template <typename T>
void AtLeast(std::vector<T>& v, int n) {
  if (static_cast<int>(v.size()) < n) v.resize(static_cast<std::size_t>(n));
}

// The shift of query q against data (kernel units) in double, for modes whose float weights all
// underflowed. Returns false when even the double weights are all 0.
bool ExactShift(const double q[3], const double* const data[3], int n, double shift[3]) {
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

}  // namespace

int MeanShiftClimber::Group(double* const modes[3], const int* rows, int n) {
  int size = 16;
  while (size < 2 * n) size *= 2;
  AtLeast(table_, size);
  const auto mask = static_cast<std::uint32_t>(size - 1);
  std::fill(table_.begin(), table_.begin() + size, -1);
  for (auto& u : unique_) AtLeast(u, Padded(n));
  AtLeast(multiplicity_, Padded(n));
  AtLeast(group_of_, n);
  int groups = 0;
  for (int i = 0; i < n; ++i) {
    const int row = rows[i];
    const float x = static_cast<float>(modes[0][row]), y = static_cast<float>(modes[1][row]),
                z = static_cast<float>(modes[2][row]);
    const std::uint32_t bx = std::bit_cast<std::uint32_t>(x), by = std::bit_cast<std::uint32_t>(y),
                        bz = std::bit_cast<std::uint32_t>(z);
    std::uint32_t slot = (bx * 0x9E3779B1u ^ by * 0x85EBCA77u ^ bz * 0xC2B2AE3Du) & mask;
    int g;
    while (true) {
      g = table_[slot];
      if (g < 0) {
        g = table_[slot] = groups++;
        unique_[0][g] = x;
        unique_[1][g] = y;
        unique_[2][g] = z;
        multiplicity_[g] = 0.0f;
        break;
      }
      if (std::bit_cast<std::uint32_t>(unique_[0][g]) == bx && std::bit_cast<std::uint32_t>(unique_[1][g]) == by &&
          std::bit_cast<std::uint32_t>(unique_[2][g]) == bz) {
        break;
      }
      slot = (slot + 1) & mask;
    }
    multiplicity_[g] += 1.0f;
    group_of_[i] = g;
  }
  for (int g = groups; g < Padded(groups); ++g) {
    for (auto& u : unique_) u[g] = kShiftPadCoordinate;
    multiplicity_[g] = 0.0f;
  }
  return groups;
}

int MeanShiftClimber::Climb(const double* const data[3], int num_data, double* const modes[3], int num_modes,
                            const MeanShiftClimbOptions& options) {
  const double stop = options.stop_fraction * kGaussianScale;
  const double stop2 = stop * stop;
  const bool stop_each = options.stop_each && !options.blurring;
  if (!options.blurring) {
    for (int d = 0; d < 3; ++d) {
      AtLeast(data_[d], Padded(num_data));
      for (int j = 0; j < num_data; ++j) data_[d][j] = static_cast<float>(data[d][j]);
      std::fill(data_[d].begin() + num_data, data_[d].begin() + Padded(num_data), kShiftPadCoordinate);
    }
  }
  // The double data of the underflow fallback: blurring shifts against the modes.
  const double* const* exact_data = options.blurring ? modes : data;
  const int exact_count = options.blurring ? num_modes : num_data;
  active_.resize(static_cast<std::size_t>(num_modes));
  for (int i = 0; i < num_modes; ++i) active_[i] = i;
  int updates = 0;
  while (updates < options.max_iterations && !active_.empty()) {
    ++updates;
    const int n = static_cast<int>(active_.size());
    const int groups = Group(modes, active_.data(), n);
    AtLeast(shifts_, 4 * groups);
    // Blurring shifts against the modes themselves (their groups, weighted by size); classic
    // against the fixed data.
    const std::vector<float>* query = unique_;
    const std::vector<float>* against = options.blurring ? unique_ : data_;
    const float* multiplicity = options.blurring ? multiplicity_.data() : nullptr;
    const int against_count = options.blurring ? Padded(groups) : Padded(num_data);
    const bool parallel = static_cast<long long>(groups) * against_count >= kMinParallelPairs;
    util::ParallelFor(groups, 16, parallel ? options.threads : 1, [&](int begin, int end) {
      for (int g = begin; g < end; ++g) {
        double* sums = &shifts_[4 * static_cast<std::size_t>(g)];
        GaussianShiftSums(&query[0][g], &query[1][g], &query[2][g], 1, against[0].data(), against[1].data(),
                          against[2].data(), multiplicity, against_count, sums);
        if (sums[0] >= kMinFloatWeightSum) {
          for (int d = 1; d <= 3; ++d) sums[d] /= sums[0];
        } else {
          const double q[3] = {query[0][g], query[1][g], query[2][g]};
          double shift[3] = {0, 0, 0};
          if (!ExactShift(q, exact_data, exact_count, shift)) shift[0] = shift[1] = shift[2] = 0.0;
          for (int d = 0; d < 3; ++d) sums[d + 1] = shift[d];
        }
      }
    });
    // sums[0] now holds the squared move of each group.
    double max_move2 = 0;
    for (int g = 0; g < groups; ++g) {
      double* sums = &shifts_[4 * static_cast<std::size_t>(g)];
      sums[0] = sums[1] * sums[1] + sums[2] * sums[2] + sums[3] * sums[3];
      max_move2 = std::max(max_move2, sums[0]);
    }
    int kept = 0;
    for (int i = 0; i < n; ++i) {
      const double* sums = &shifts_[4 * static_cast<std::size_t>(group_of_[i])];
      const int row = active_[i];
      for (int d = 0; d < 3; ++d) modes[d][row] += sums[d + 1];
      if (stop_each && !(sums[0] < stop2)) active_[kept++] = row;
    }
    if (stop_each) {
      active_.resize(static_cast<std::size_t>(kept));
    } else if (max_move2 < stop2) {
      break;
    }
  }
  return updates;
}

}  // namespace posevote::geometry
