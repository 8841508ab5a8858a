#include "voting/meanshift_kernel.h"

#include <algorithm>

#include "voting/cpu.h"

namespace posevote::voting {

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
  const bool avx2 = ActiveSimdLevel() >= SimdLevel::kAvx2;
  if (multiplicity != nullptr) {
    (avx2 ? &ShiftSumsAvx2<true> : &ShiftSumsBaseline<true>)(query_x, query_y, query_z, num_queries, data_x, data_y,
                                                             data_z, multiplicity, num_data, out);
  } else {
    (avx2 ? &ShiftSumsAvx2<false> : &ShiftSumsBaseline<false>)(query_x, query_y, query_z, num_queries, data_x, data_y,
                                                               data_z, nullptr, num_data, out);
  }
}

}  // namespace posevote::voting
