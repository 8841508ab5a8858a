// Run-time CPU dispatch for the hand-vectorised loops (geometry/meanshift.cc, the voting plugins'
// line_solver.cc and ransac.cc). Each loop is compiled for baseline x86-64 and, through function
// target attributes (never through global -m flags, which would change Eigen's ABI against
// Debian's PCL and Ceres), for AVX2+FMA and — the line accumulation only — AVX-512;
// ActiveSimdLevel() picks the best the CPU runs, capped by LimitSimdLevel().
#pragma once

namespace posevote::util {

enum class SimdLevel { kBaseline = 0, kAvx2 = 1, kAvx512 = 2 };

// The best level this CPU supports (AVX2: avx2+fma; AVX-512: also avx512f, avx512vl, avx512dq).
SimdLevel SupportedSimdLevel();
// min(SupportedSimdLevel(), the limit); the limit starts at kAvx512.
SimdLevel ActiveSimdLevel();
// Caps the level used from now on, process-wide (tests run each build; benchmarks compare
// them). Atomic; calls already running keep the level they started with.
void LimitSimdLevel(SimdLevel limit);

}  // namespace posevote::util
