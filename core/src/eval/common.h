// Private to core/eval: small helpers its sources share.
#pragma once

#include <limits>
#include <numeric>
#include <vector>

namespace posevote::eval::internal {

inline constexpr double kInf = std::numeric_limits<double>::infinity();

// The arithmetic mean; 0 for no values (an empty group scores 0, as bop_toolkit's averages).
inline double Mean(const std::vector<double>& values) {
  if (values.empty()) return 0;
  return std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size());
}

}  // namespace posevote::eval::internal
