#include "voting/line_solver.h"

#include <immintrin.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <string>
#include <type_traits>
#include <utility>

#include "posevote/util/cpu.h"
#include "voting/vote_input.h"

namespace posevote::voting {

using util::ActiveSimdLevel;
using util::SimdLevel;

namespace {

// The loops run on GCC vector extensions. One template over the number type T serves the vector
// loops (T = Isa::Vec) and the vote-by-vote fallback (T = double); an Isa trait supplies the
// vector type and its loads:
//   BaselineIsa  4 doubles, two SSE2 halves per operation
//   Avx2Isa      4 doubles, one ymm register (AVX2+FMA)
//   Avx512Isa    8 doubles, one zmm register, 32 registers (AVX-512F/VL/DQ; DQ turns a vector
//                comparison into a vector without a trip through scalars)
typedef double Double4 __attribute__((vector_size(32)));
typedef double Double8 __attribute__((vector_size(64)));
typedef float Float4 __attribute__((vector_size(16)));
typedef float Float8 __attribute__((vector_size(32)));
typedef int Int4 __attribute__((vector_size(16)));
typedef int Int8 __attribute__((vector_size(32)));

// Votes per block: one finiteness check, one conversion to double (a multiple of every lane count).
constexpr int kVoteBlock = 64;

template <typename T>
constexpr int LanesOf() {
  if constexpr (std::is_same_v<T, double>) {
    return 1;
  } else {
    return static_cast<int>(sizeof(T) / sizeof(double));
  }
}

// Running sums of LineMoments, per lane; count is kept in T as well (0/1 per lane).
// Each vote adds one term to each sum, so that every sum is one add on its dependency chain.
// alignas(64): outside an AVX function GCC gives a wide vector type only 16-byte alignment,
// while code built for AVX assumes its full width (aligned moves); this makes them agree.
template <typename T>
struct alignas(64) Sums {
  T axx{}, axy{}, axz{}, ayy{}, ayz{}, azz{}, bx{}, by{}, bz{}, s{}, count{};

  void Add(const Sums& o) {
    axx += o.axx, axy += o.axy, axz += o.axz, ayy += o.ayy, ayz += o.ayz, azz += o.azz;
    bx += o.bx, by += o.by, bz += o.bz, s += o.s, count += o.count;
  }
  // NaN/inf anywhere in the inputs makes some sum non-finite (0·inf and inf − inf are NaN).
  bool AllFinite() const {
    const T all = axx + axy + axz + ayy + ayz + azz + bx + by + bz + s;
    const T zero = all - all;
    if constexpr (std::is_same_v<T, double>) {
      return zero == 0.0;
    } else {
      for (int l = 0; l < LanesOf<T>(); ++l) {
        if (!(zero[l] == 0.0)) return false;
      }
      return true;
    }
  }
};

struct Context {
  double estimate[3];
  double scale, inv_scale2;
};

Context MakeContext(const LineReweighting& rw) {
  Context ctx;
  for (int d = 0; d < 3; ++d) ctx.estimate[d] = rw.estimate[d];
  ctx.scale = rw.scale_m;
  ctx.inv_scale2 = 1.0 / (rw.scale_m * rw.scale_m);
  return ctx;
}

// Adds the votes (point x y z relative to the origin, offset a b c, confidence conf) to `sums`:
//   A += c (I − o oᵀ/‖o‖²),  b += c (p − o (o·p)/‖o‖²),  s += c (‖p‖² − (o·p)²/‖o‖²).
// With kMaskInvalid an unusable vote (vote_input.h) adds nothing; without it only weights ≤ 0
// are masked, and a non-finite input shows up as a non-finite sum (the caller then redoes that
// block with the mask).
template <typename T, RobustLoss kLoss, bool kMaskInvalid>
inline void AddVotes(const T& x, const T& y, const T& z, const T& a, const T& b, const T& c, const T& conf,
                     const Context& ctx, Sums<T>& s) {
  const T zero{};
  const T one = zero + 1.0;
  const T n2 = a * a + b * b + c * c;
  if constexpr (kMaskInvalid) {
    const bool ok = IsFiniteValue(x + y + z) && IsFiniteValue(n2) && n2 > 0.0 && IsFiniteValue(conf) && conf > 0.0;
    if (!ok) return;
  }
  // Comparisons are vector against vector, and each ends in a select of one of its operands:
  // other forms (against a scalar, or a 0/1 mask used in arithmetic) GCC 12 scalarises for
  // AVX-512.
  const T positive = conf > zero ? one : zero;
  T cw = conf * positive;
  s.count += positive;
  const T inv_n2 = one / n2;
  if constexpr (kLoss != RobustLoss::kNone) {
    const T dx = ctx.estimate[0] - x, dy = ctx.estimate[1] - y, dz = ctx.estimate[2] - z;
    const T od = a * dx + b * dy + c * dz;
    const T r2_raw = dx * dx + dy * dy + dz * dz - od * od * inv_n2;
    const T r2 = r2_raw > zero ? r2_raw : zero;
    if constexpr (kLoss == RobustLoss::kHuber) {
      // min(1, s/r) = s / max(r, s).
      const T scale = zero + ctx.scale;
      T root;
      if constexpr (std::is_same_v<T, double>) {
        root = std::sqrt(r2);
      } else {
        for (int l = 0; l < LanesOf<T>(); ++l) root[l] = std::sqrt(r2[l]);
      }
      cw *= scale / (root > scale ? root : scale);
    } else {
      cw *= one / (one + r2 * ctx.inv_scale2);
    }
  }
  const T u = cw * inv_n2;
  const T op = a * x + b * y + c * z;
  const T ua = u * a, ub = u * b, uc = u * c;
  s.axx += cw - ua * a;
  s.ayy += cw - ub * b;
  s.azz += cw - uc * c;
  s.axy -= ua * b;
  s.axz -= ua * c;
  s.ayz -= ub * c;
  s.bx += cw * x - ua * op;
  s.by += cw * y - ub * op;
  s.bz += cw * z - uc * op;
  s.s += cw * (x * x + y * y + z * z) - (u * op) * op;
}

// 4 (8) consecutive xyz rows, 12 (24) floats → one float vector per coordinate.
inline void DeinterleaveRows(const float* rows, Float4& x, Float4& y, Float4& z) {
  Float4 r0, r1, r2;  // x0 y0 z0 x1 | y1 z1 x2 y2 | z2 x3 y3 z3
  __builtin_memcpy(&r0, rows, sizeof(r0));
  __builtin_memcpy(&r1, rows + 4, sizeof(r1));
  __builtin_memcpy(&r2, rows + 8, sizeof(r2));
  x = __builtin_shufflevector(__builtin_shufflevector(r0, r1, 0, 3, 6, 6), r2, 0, 1, 2, 5);
  y = __builtin_shufflevector(__builtin_shufflevector(r0, r1, 1, 4, 7, 7), r2, 0, 1, 2, 6);
  z = __builtin_shufflevector(__builtin_shufflevector(r0, r1, 2, 5, 5, 5), r2, 0, 1, 4, 7);
}
inline void DeinterleaveRows(const float* rows, Float8& x, Float8& y, Float8& z) {
  Float8 r0, r1, r2;  // x0 y0 z0 x1 y1 z1 x2 y2 | z2 x3 y3 z3 x4 y4 z4 x5 | y5 z5 x6 y6 z6 x7 y7 z7
  __builtin_memcpy(&r0, rows, sizeof(r0));
  __builtin_memcpy(&r1, rows + 8, sizeof(r1));
  __builtin_memcpy(&r2, rows + 16, sizeof(r2));
  x = __builtin_shufflevector(__builtin_shufflevector(r0, r1, 0, 3, 6, 9, 12, 15, 0, 0), r2, 0, 1, 2, 3, 4, 5, 10, 13);
  y = __builtin_shufflevector(__builtin_shufflevector(r0, r1, 1, 4, 7, 10, 13, 0, 0, 0), r2, 0, 1, 2, 3, 4, 8, 11, 14);
  z = __builtin_shufflevector(__builtin_shufflevector(r0, r1, 2, 5, 8, 11, 14, 0, 0, 0), r2, 0, 1, 2, 3, 4, 9, 12, 15);
}

// The instruction-set traits. Float → double is the one step written with intrinsics: GCC 12
// lowers __builtin_convertvector of a float vector to halves of the target width.
struct BaselineIsa {
  using Vec = Double4;
  using FloatVec = Float4;
  static void ToDouble(const FloatVec& f, Vec& d) { d = __builtin_convertvector(f, Vec); }
};
struct Avx2Isa {
  using Vec = Double4;
  using FloatVec = Float4;
  __attribute__((target("avx2,fma"))) static void ToDouble(const FloatVec& f, Vec& d) {
    d = reinterpret_cast<Vec>(_mm256_cvtps_pd(reinterpret_cast<__m128>(f)));
  }
};
#define POSEVOTE_AVX512_TARGET "avx512f,avx512vl,avx512dq,avx2,fma"
struct Avx512Isa {
  using Vec = Double8;
  using FloatVec = Float8;
  __attribute__((target(POSEVOTE_AVX512_TARGET))) static void ToDouble(const FloatVec& f, Vec& d) {
    // The zero-masked form: GCC 12's plain _mm512_cvtps_pd trips -Wmaybe-uninitialized.
    d = reinterpret_cast<Vec>(_mm512_maskz_cvtps_pd(0xFF, reinterpret_cast<__m256>(f)));
  }
};

template <typename Isa>
inline void LoadRows(const float* rows, typename Isa::Vec& x, typename Isa::Vec& y, typename Isa::Vec& z) {
  typename Isa::FloatVec fx, fy, fz;
  DeinterleaveRows(rows, fx, fy, fz);
  Isa::ToDouble(fx, x);
  Isa::ToDouble(fy, y);
  Isa::ToDouble(fz, z);
}

template <typename Isa, bool kWeighted>
inline void LoadWeights(const float* weights, typename Isa::Vec& conf) {
  if constexpr (kWeighted) {
    typename Isa::FloatVec f;
    __builtin_memcpy(&f, weights, sizeof(f));
    Isa::ToDouble(f, conf);
  } else {
    conf = typename Isa::Vec{} + 1.0;
  }
}

// The rows indices[0..lanes) of an xyz array → one vector per coordinate.
template <typename T>
inline void GatherRows(const float* rows, const int* indices, T& x, T& y, T& z) {
  for (int l = 0; l < LanesOf<T>(); ++l) {
    x[l] = rows[3 * indices[l]];
    y[l] = rows[3 * indices[l] + 1];
    z[l] = rows[3 * indices[l] + 2];
  }
}

// Votes begin..end (through `indices` when given) one at a time, with the full usability mask.
template <bool kWeighted, RobustLoss kLoss>
void AddMaskedVotes(const LineField& field, const int* indices, int begin, int end, const Context& ctx,
                    Sums<double>& sums) {
  for (int k = begin; k < end; ++k) {
    const int i = indices != nullptr ? indices[k] : k;
    const float* p = field.points + 3 * i;
    const float* o = field.offsets + 3 * i;
    const double conf = kWeighted ? double{field.weights[i]} : 1.0;
    AddVotes<double, kLoss, /*kMaskInvalid=*/true>(p[0] - field.origin[0], p[1] - field.origin[1],
                                                   p[2] - field.origin[2], o[0], o[1], o[2], conf, ctx, sums);
  }
}

template <typename T>
double SumLanes(const T& v) {
  double s = 0;
  for (int l = 0; l < LanesOf<T>(); ++l) s += v[l];
  return s;
}

template <typename T>
LineMoments ToMoments(const Sums<T>& total, const Sums<double>& rest) {
  LineMoments m;
  m.a[0] = SumLanes(total.axx) + rest.axx;
  m.a[1] = SumLanes(total.axy) + rest.axy;
  m.a[2] = SumLanes(total.axz) + rest.axz;
  m.a[3] = SumLanes(total.ayy) + rest.ayy;
  m.a[4] = SumLanes(total.ayz) + rest.ayz;
  m.a[5] = SumLanes(total.azz) + rest.azz;
  m.b[0] = SumLanes(total.bx) + rest.bx;
  m.b[1] = SumLanes(total.by) + rest.by;
  m.b[2] = SumLanes(total.bz) + rest.bz;
  m.s = SumLanes(total.s) + rest.s;
  m.weight = 0.5 * (m.a[0] + m.a[3] + m.a[5]);
  m.count = static_cast<int>(SumLanes(total.count) + rest.count);
  return m;
}

// The votes indices[0..n) of one field: vector groups in blocks of kVoteBlock, a block with a
// non-finite sum redone masked, the last n mod lanes masked.
template <typename Isa, bool kWeighted, RobustLoss kLoss>
LineMoments AccumulateIndexedBody(const LineField& field, const int* indices, int n, const LineReweighting& rw) {
  using Vec = typename Isa::Vec;
  constexpr int kLanes = LanesOf<Vec>();
  const Context ctx = MakeContext(rw);
  Sums<Vec> total;
  Sums<double> rest;
  const int vector_end = n / kLanes * kLanes;
  for (int begin = 0; begin < vector_end; begin += kVoteBlock) {
    const int end = std::min(begin + kVoteBlock, vector_end);
    Sums<Vec> block;
    for (int k = begin; k < end; k += kLanes) {
      Vec x, y, z, a, b, c, conf;
      GatherRows(field.points, indices + k, x, y, z);
      x -= field.origin[0];
      y -= field.origin[1];
      z -= field.origin[2];
      GatherRows(field.offsets, indices + k, a, b, c);
      for (int l = 0; l < kLanes; ++l) conf[l] = kWeighted ? double{field.weights[indices[k + l]]} : 1.0;
      AddVotes<Vec, kLoss, /*kMaskInvalid=*/false>(x, y, z, a, b, c, conf, ctx, block);
    }
    if (block.AllFinite()) {
      total.Add(block);
    } else {
      AddMaskedVotes<kWeighted, kLoss>(field, indices, begin, end, ctx, rest);
    }
  }
  AddMaskedVotes<kWeighted, kLoss>(field, indices, vector_end, n, ctx, rest);
  return ToMoments(total, rest);
}

// Per-field state of one sweep (aligned like Sums).
template <typename Vec>
struct alignas(64) SweepState {
  Context ctx;
  Sums<Vec> total;
  Sums<double> rest;
};

// One block of `count` (a multiple of the lanes) votes of one field, rows begin.., the block's
// points already converted and centred in bx/by/bz.
template <typename Isa, bool kWeighted, RobustLoss kLoss>
void SweepBlock(const double* bx, const double* by, const double* bz, int count, const LineField& field, int begin,
                SweepState<typename Isa::Vec>& state) {
  using Vec = typename Isa::Vec;
  constexpr int kLanes = LanesOf<Vec>();
  Sums<Vec> block;
  for (int k = 0; k < count; k += kLanes) {
    Vec x, y, z, a, b, c, conf;
    __builtin_memcpy(&x, bx + k, sizeof(x));
    __builtin_memcpy(&y, by + k, sizeof(y));
    __builtin_memcpy(&z, bz + k, sizeof(z));
    LoadRows<Isa>(field.offsets + 3 * (begin + k), a, b, c);
    LoadWeights<Isa, kWeighted>(field.weights + (kWeighted ? begin + k : 0), conf);
    AddVotes<Vec, kLoss, /*kMaskInvalid=*/false>(x, y, z, a, b, c, conf, state.ctx, block);
  }
  if (block.AllFinite()) {
    state.total.Add(block);
  } else {
    AddMaskedVotes<kWeighted, kLoss>(field, nullptr, begin, begin + count, state.ctx, state.rest);
  }
}

template <typename Isa, bool kWeighted>
void SweepBlockLoss(const double* bx, const double* by, const double* bz, int count, const LineField& field, int begin,
                    RobustLoss loss, SweepState<typename Isa::Vec>& state) {
  switch (loss) {
    case RobustLoss::kNone:
      return SweepBlock<Isa, kWeighted, RobustLoss::kNone>(bx, by, bz, count, field, begin, state);
    case RobustLoss::kHuber:
      return SweepBlock<Isa, kWeighted, RobustLoss::kHuber>(bx, by, bz, count, field, begin, state);
    case RobustLoss::kCauchy:
      return SweepBlock<Isa, kWeighted, RobustLoss::kCauchy>(bx, by, bz, count, field, begin, state);
  }
}

template <bool kWeighted>
void AddMaskedLoss(const LineField& field, int begin, int end, RobustLoss loss, const Context& ctx,
                   Sums<double>& sums) {
  switch (loss) {
    case RobustLoss::kNone:
      return AddMaskedVotes<kWeighted, RobustLoss::kNone>(field, nullptr, begin, end, ctx, sums);
    case RobustLoss::kHuber:
      return AddMaskedVotes<kWeighted, RobustLoss::kHuber>(field, nullptr, begin, end, ctx, sums);
    case RobustLoss::kCauchy:
      return AddMaskedVotes<kWeighted, RobustLoss::kCauchy>(field, nullptr, begin, end, ctx, sums);
  }
}

// The sweep: blocks of kVoteBlock points, each converted once into double (centred) and then added
// to every active field.
template <typename Isa>
void SweepBody(const float* points, int num_points, const double origin[3], std::vector<LineSweep>& sweeps) {
  using Vec = typename Isa::Vec;
  constexpr int kLanes = LanesOf<Vec>();
  const int num_fields = static_cast<int>(sweeps.size());
  std::vector<SweepState<Vec>> states(num_fields);
  std::vector<LineField> fields(num_fields);
  for (int f = 0; f < num_fields; ++f) {
    states[f].ctx = MakeContext(sweeps[f].reweighting);
    fields[f].points = points;
    fields[f].offsets = sweeps[f].offsets;
    fields[f].weights = sweeps[f].weights;
    for (int d = 0; d < 3; ++d) fields[f].origin[d] = origin[d];
  }
  alignas(64) double bx[kVoteBlock], by[kVoteBlock], bz[kVoteBlock];
  const int vector_end = num_points / kLanes * kLanes;
  for (int begin = 0; begin < vector_end; begin += kVoteBlock) {
    const int count = std::min(kVoteBlock, vector_end - begin);
    for (int k = 0; k < count; k += kLanes) {
      Vec x, y, z;
      LoadRows<Isa>(points + 3 * (begin + k), x, y, z);
      x -= origin[0];
      y -= origin[1];
      z -= origin[2];
      __builtin_memcpy(bx + k, &x, sizeof(x));
      __builtin_memcpy(by + k, &y, sizeof(y));
      __builtin_memcpy(bz + k, &z, sizeof(z));
    }
    for (int f = 0; f < num_fields; ++f) {
      if (!sweeps[f].active) continue;
      if (fields[f].weights != nullptr) {
        SweepBlockLoss<Isa, true>(bx, by, bz, count, fields[f], begin, sweeps[f].reweighting.loss, states[f]);
      } else {
        SweepBlockLoss<Isa, false>(bx, by, bz, count, fields[f], begin, sweeps[f].reweighting.loss, states[f]);
      }
    }
  }
  for (int f = 0; f < num_fields; ++f) {
    if (!sweeps[f].active) continue;
    const RobustLoss loss = sweeps[f].reweighting.loss;
    if (fields[f].weights != nullptr) {
      AddMaskedLoss<true>(fields[f], vector_end, num_points, loss, states[f].ctx, states[f].rest);
    } else {
      AddMaskedLoss<false>(fields[f], vector_end, num_points, loss, states[f].ctx, states[f].rest);
    }
    sweeps[f].moments = ToMoments(states[f].total, states[f].rest);
  }
}

// Entry points: the bodies flattened into one build per instruction set (flatten rather than
// always_inline, so that each ISA's helpers inline into that ISA's build only).
using SweepFn = void (*)(const float*, int, const double*, std::vector<LineSweep>&);
using AccumulateFn = LineMoments (*)(const LineField&, const int*, int, const LineReweighting&);

__attribute__((flatten)) void SweepBaseline(const float* points, int n, const double* origin,
                                            std::vector<LineSweep>& sweeps) {
  SweepBody<BaselineIsa>(points, n, origin, sweeps);
}
__attribute__((target("avx2,fma"), flatten)) void SweepAvx2(const float* points, int n, const double* origin,
                                                            std::vector<LineSweep>& sweeps) {
  SweepBody<Avx2Isa>(points, n, origin, sweeps);
}
__attribute__((target(POSEVOTE_AVX512_TARGET), flatten)) void SweepAvx512(const float* points, int n,
                                                                          const double* origin,
                                                                          std::vector<LineSweep>& sweeps) {
  SweepBody<Avx512Isa>(points, n, origin, sweeps);
}

template <bool kWeighted, RobustLoss kLoss>
__attribute__((flatten)) LineMoments AccumulateBaseline(const LineField& field, const int* indices, int n,
                                                        const LineReweighting& rw) {
  return AccumulateIndexedBody<BaselineIsa, kWeighted, kLoss>(field, indices, n, rw);
}
template <bool kWeighted, RobustLoss kLoss>
__attribute__((target("avx2,fma"), flatten)) LineMoments AccumulateAvx2(const LineField& field, const int* indices,
                                                                        int n, const LineReweighting& rw) {
  return AccumulateIndexedBody<Avx2Isa, kWeighted, kLoss>(field, indices, n, rw);
}
template <bool kWeighted, RobustLoss kLoss>
__attribute__((target(POSEVOTE_AVX512_TARGET), flatten)) LineMoments AccumulateAvx512(const LineField& field,
                                                                                      const int* indices, int n,
                                                                                      const LineReweighting& rw) {
  return AccumulateIndexedBody<Avx512Isa, kWeighted, kLoss>(field, indices, n, rw);
}
#undef POSEVOTE_AVX512_TARGET

template <bool kWeighted, RobustLoss kLoss>
AccumulateFn PickIsa(SimdLevel level) {
  switch (level) {
    case SimdLevel::kAvx512:
      return &AccumulateAvx512<kWeighted, kLoss>;
    case SimdLevel::kAvx2:
      return &AccumulateAvx2<kWeighted, kLoss>;
    case SimdLevel::kBaseline:
      break;
  }
  return &AccumulateBaseline<kWeighted, kLoss>;
}

template <bool kWeighted>
AccumulateFn PickLoss(RobustLoss loss, SimdLevel level) {
  switch (loss) {
    case RobustLoss::kHuber:
      return PickIsa<kWeighted, RobustLoss::kHuber>(level);
    case RobustLoss::kCauchy:
      return PickIsa<kWeighted, RobustLoss::kCauchy>(level);
    case RobustLoss::kNone:
      break;
  }
  return PickIsa<kWeighted, RobustLoss::kNone>(level);
}

}  // namespace

LineField MakeLineField(const float* points, const float* offsets, const float* weights,
                        const Eigen::Vector3d& origin) {
  LineField field;
  field.points = points;
  field.offsets = offsets;
  field.weights = weights;
  for (int d = 0; d < 3; ++d) field.origin[d] = origin(d);
  return field;
}

Eigen::Vector3d FiniteCentroid(const float* points, int num_points) {
  double sum[3] = {0, 0, 0};
  int finite = 0;
  for (int i = 0; i < num_points; ++i) {
    const double x = points[3 * i], y = points[3 * i + 1], z = points[3 * i + 2];
    if (!IsFiniteValue(x + y + z)) continue;
    sum[0] += x;
    sum[1] += y;
    sum[2] += z;
    ++finite;
  }
  if (finite == 0) return Eigen::Vector3d::Zero();
  return Eigen::Vector3d(sum[0], sum[1], sum[2]) / finite;
}

int CountLineInliers(const LineField& field, const int* indices, int n, const Eigen::Vector3d& centred,
                     double radius_m) {
  const double radius2 = radius_m * radius_m;
  int inliers = 0;
  for (int k = 0; k < n; ++k) {
    const int i = indices != nullptr ? indices[k] : k;
    const float* p = field.points + 3 * i;
    const float* o = field.offsets + 3 * i;
    const double conf = field.weights != nullptr ? double{field.weights[i]} : 1.0;
    const double dx = centred(0) - (p[0] - field.origin[0]), dy = centred(1) - (p[1] - field.origin[1]),
                 dz = centred(2) - (p[2] - field.origin[2]);
    const double n2 = double{o[0]} * o[0] + double{o[1]} * o[1] + double{o[2]} * o[2];
    const double od = o[0] * dx + o[1] * dy + o[2] * dz;
    const bool usable =
        IsFiniteValue(dx + dy + dz) && IsFiniteValue(n2) && n2 > 0.0 && IsFiniteValue(conf) && conf > 0.0;
    inliers += (usable && dx * dx + dy * dy + dz * dz - od * od / n2 <= radius2) ? 1 : 0;
  }
  return inliers;
}

LineMoments AccumulateLines(const LineField& field, const int* indices, int n, const LineReweighting* reweighting) {
  const LineReweighting none;
  const LineReweighting& rw = reweighting != nullptr ? *reweighting : none;
  const SimdLevel level = ActiveSimdLevel();
  const AccumulateFn fn = field.weights != nullptr ? PickLoss<true>(rw.loss, level) : PickLoss<false>(rw.loss, level);
  return fn(field, indices, n, rw);
}

void SweepLines(const float* points, int num_points, const double origin[3], std::vector<LineSweep>& sweeps) {
  SweepFn fn = &SweepBaseline;
  switch (ActiveSimdLevel()) {
    case SimdLevel::kAvx512:
      fn = &SweepAvx512;
      break;
    case SimdLevel::kAvx2:
      fn = &SweepAvx2;
      break;
    case SimdLevel::kBaseline:
      break;
  }
  fn(points, num_points, origin, sweeps);
}

LineSolution SolveLines(const LineMoments& m, const Eigen::Vector3d& origin) {
  LineSolution s;
  s.position = origin;
  s.count = m.count;
  s.inliers = m.count;
  if (m.count == 0 || !(m.weight > 0.0)) {
    s.status = util::Degenerate("no usable votes (all NaN/inf, zero offsets or zero weights)");
    return s;
  }
  Eigen::Matrix3d a;
  a << m.a[0], m.a[1], m.a[2],  //
      m.a[1], m.a[3], m.a[4],   //
      m.a[2], m.a[4], m.a[5];
  const Eigen::Vector3d b(m.b[0], m.b[1], m.b[2]);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(a);
  const Eigen::Vector3d& lambda = eigen.eigenvalues();  // ascending
  const Eigen::Matrix3d& u = eigen.eigenvectors();
  const double threshold = kRankTolerance * lambda(2);
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  Eigen::Matrix3d pinv = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d range = Eigen::Matrix3d::Zero();
  for (int k = 0; k < 3; ++k) {
    if (!(lambda(k) > threshold)) continue;
    ++s.rank;
    const Eigen::Vector3d uk = u.col(k);
    x += uk * (uk.dot(b) / lambda(k));
    pinv.noalias() += uk * uk.transpose() / lambda(k);
    range.noalias() += uk * uk.transpose();
  }
  s.centred = x;
  // Full rank: the unique solution. Otherwise lstsq's answer on the uncentred system: the
  // solutions are origin + x + null(A), and the one of least norm drops origin's null part.
  s.position = s.rank == 3 ? Eigen::Vector3d(origin + x) : Eigen::Vector3d(x + range * origin);
  const double sse = std::max(0.0, x.dot(a * x) - 2.0 * b.dot(x) + m.s);
  s.spread_m = std::sqrt(sse / m.weight);
  s.covariance = sse / std::max(2 * m.count - 3, 1) * pinv;
  s.condition = lambda(0) > 0.0 ? lambda(2) / lambda(0) : std::numeric_limits<double>::infinity();
  if (m.count == 1) {
    s.status = util::Degenerate("only one usable vote, and one line fixes no point: minimum-norm point on it");
  } else if (s.rank < 3) {
    s.status = util::Degenerate("the vote lines are (nearly) parallel (normal matrix rank " + std::to_string(s.rank) +
                                "): minimum-norm solution");
  }
  return s;
}

LineSolution VoteLines(const LineField& field, const int* indices, int n, const RobustSettings& robust) {
  const Eigen::Vector3d origin(field.origin[0], field.origin[1], field.origin[2]);
  LineSolution solution = SolveLines(AccumulateLines(field, indices, n), origin);
  if (robust.loss == RobustLoss::kNone || solution.count < 2) return solution;
  LineReweighting rw;
  rw.loss = robust.loss;
  rw.scale_m = robust.scale_m;
  for (int iteration = 0; iteration < robust.iterations; ++iteration) {
    for (int d = 0; d < 3; ++d) rw.estimate[d] = solution.centred(d);
    LineSolution next = SolveLines(AccumulateLines(field, indices, n, &rw), origin);
    const double step = (next.centred - solution.centred).norm();
    solution = std::move(next);
    if (step < kIrlsStepTolerance_m) break;
  }
  solution.inliers = CountLineInliers(field, indices, n, solution.centred, robust.scale_m);
  return solution;
}

std::vector<LineSolution> VoteAllLines(const pipeline::VoteInput& input, const Eigen::Vector3d& origin,
                                       const RobustSettings& robust) {
  const int num_fields = input.num_fields();
  const int num_points = input.num_points();
  const float* points = input.points_data();
  const double o[3] = {origin(0), origin(1), origin(2)};
  std::vector<LineSweep> sweeps(num_fields);
  for (int f = 0; f < num_fields; ++f) {
    sweeps[f].offsets = input.field_offsets(f);
    sweeps[f].weights = input.field_weights(f);
  }
  SweepLines(points, num_points, o, sweeps);
  std::vector<LineSolution> solutions(num_fields);
  bool moving = false;
  for (int f = 0; f < num_fields; ++f) {
    solutions[f] = SolveLines(sweeps[f].moments, origin);
    sweeps[f].active = robust.loss != RobustLoss::kNone && solutions[f].count >= 2;
    sweeps[f].reweighting.loss = robust.loss;
    sweeps[f].reweighting.scale_m = robust.scale_m;
    moving = moving || sweeps[f].active;
  }
  for (int iteration = 0; moving && iteration < robust.iterations; ++iteration) {
    for (int f = 0; f < num_fields; ++f) {
      for (int d = 0; d < 3; ++d) sweeps[f].reweighting.estimate[d] = solutions[f].centred(d);
    }
    SweepLines(points, num_points, o, sweeps);
    moving = false;
    for (int f = 0; f < num_fields; ++f) {
      if (!sweeps[f].active) continue;
      LineSolution next = SolveLines(sweeps[f].moments, origin);
      const double step = (next.centred - solutions[f].centred).norm();
      solutions[f] = std::move(next);
      sweeps[f].active = step >= kIrlsStepTolerance_m;
      moving = moving || sweeps[f].active;
    }
  }
  if (robust.loss != RobustLoss::kNone) {
    for (int f = 0; f < num_fields; ++f) {
      if (solutions[f].count < 2) continue;
      const LineField field = MakeLineField(points, sweeps[f].offsets, sweeps[f].weights, origin);
      solutions[f].inliers = CountLineInliers(field, nullptr, num_points, solutions[f].centred, robust.scale_m);
    }
  }
  return solutions;
}

void StoreLineSolution(const LineSolution& solution, int field, pipeline::Keypoints& keypoints) {
  keypoints.positions.row(field) = solution.position.transpose();
  keypoints.covariances[field] = solution.covariance;
  keypoints.spread_m[field] = solution.spread_m;
  keypoints.condition[field] = solution.condition;
  keypoints.inlier_counts[field] = solution.inliers;
  keypoints.field_status[field] =
      solution.status.ok() ? util::Status::Ok()
                           : util::Status(solution.status.code(), FieldMessage(field, solution.status.message()));
}

}  // namespace posevote::voting
