// The frame size of the preprocessing tests (YCB-Video's 640×480), shared by the test files of
// one binary (compiled in unity batches: tests/CMakeLists.txt).
#pragma once

namespace posevote::geometry::testing {

inline constexpr int kRows = 480;
inline constexpr int kCols = 640;

}  // namespace posevote::geometry::testing
