#include "posevote/util/cpu.h"

#include <atomic>

namespace posevote::util {

namespace {
std::atomic<int> simd_limit{static_cast<int>(SimdLevel::kAvx512)};
}  // namespace

SimdLevel SupportedSimdLevel() {
  static const SimdLevel level = [] {
    if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma")) return SimdLevel::kBaseline;
    if (!__builtin_cpu_supports("avx512f") || !__builtin_cpu_supports("avx512vl") ||
        !__builtin_cpu_supports("avx512dq")) {
      return SimdLevel::kAvx2;
    }
    return SimdLevel::kAvx512;
  }();
  return level;
}

SimdLevel ActiveSimdLevel() {
  const int supported = static_cast<int>(SupportedSimdLevel());
  const int limit = simd_limit.load(std::memory_order_relaxed);
  return static_cast<SimdLevel>(supported < limit ? supported : limit);
}

void LimitSimdLevel(SimdLevel limit) { simd_limit.store(static_cast<int>(limit), std::memory_order_relaxed); }

}  // namespace posevote::util
