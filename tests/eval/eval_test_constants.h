// Constants shared by the eval test files (one definition per test binary, which is compiled in
// unity batches: tests/CMakeLists.txt).
#pragma once

#include <limits>

namespace posevote::eval::testing {

inline constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace posevote::eval::testing
