// PV_CHECK: programmer-error checks that stay on in Release builds.
//
// These abort with file:line and a message. They are for broken invariants inside the
// library (a bug), never for validating user input: user input goes through
// util::Diagnostics or a Status, and never aborts.
#pragma once

#include <sstream>
#include <string>

namespace posevote::util {
[[noreturn]] void CheckFailed(const char* file, int line, const char* condition, const std::string& message);
}  // namespace posevote::util

#define PV_CHECK(condition)                                                            \
  do {                                                                                 \
    if (!(condition)) ::posevote::util::CheckFailed(__FILE__, __LINE__, #condition, ""); \
  } while (false)

#define PV_CHECK_MSG(condition, message_stream)                                    \
  do {                                                                             \
    if (!(condition)) {                                                            \
      std::ostringstream pv_check_os_;                                             \
      pv_check_os_ << message_stream;                                              \
      ::posevote::util::CheckFailed(__FILE__, __LINE__, #condition, pv_check_os_.str()); \
    }                                                                              \
  } while (false)
