// Status and Result<T>: outcomes of operations that can fail for reasons outside the
// program's control (bad input, missing files, degenerate data). "Too few points" is a
// Status, not a crash and not an exception.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

#include "posevote/util/check.h"

namespace posevote::util {

// Error categories. Tests assert on the category; messages are for people.
enum class StatusCode {
  kOk = 0,
  kInvalidArgument,    // a value is out of its domain (user input or config)
  kNotFound,           // a file, key, plugin or object does not exist
  kParseError,         // a file exists but cannot be parsed
  kIoError,            // reading or writing failed
  kAbiMismatch,        // a plugin library was built against another framework ABI
  kAlreadyExists,      // a duplicate key
  kFailedPrecondition, // inputs are valid but cannot feed this stage
  kDegenerate,         // the data is valid but carries too little information (e.g. parallel lines)
  kInternal,           // an unexpected failure (a caught exception, a library error)
  kResourceExhausted,  // out of memory (a std::bad_alloc caught), or a size beyond a stated limit
};

std::string_view StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return {}; }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "code_name: message", or "ok".
  std::string ToString() const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status ParseError(std::string m) { return {StatusCode::kParseError, std::move(m)}; }
inline Status IoError(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status FailedPrecondition(std::string m) { return {StatusCode::kFailedPrecondition, std::move(m)}; }
inline Status Degenerate(std::string m) { return {StatusCode::kDegenerate, std::move(m)}; }
inline Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }
inline Status ResourceExhausted(std::string m) { return {StatusCode::kResourceExhausted, std::move(m)}; }

// A value or a non-OK Status.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : data_(std::move(value)) {}  // NOLINT(google-explicit-constructor)
  Result(Status status) : data_(std::move(status)) {  // NOLINT(google-explicit-constructor)
    PV_CHECK_MSG(!std::get<Status>(data_).ok(), "Result constructed from an OK Status without a value");
  }

  bool ok() const { return std::holds_alternative<T>(data_); }
  const Status& status() const {
    static const Status kOk;
    return ok() ? kOk : std::get<Status>(data_);
  }
  T& value() & {
    PV_CHECK_MSG(ok(), "Result::value() on error: " << status().ToString());
    return std::get<T>(data_);
  }
  const T& value() const& {
    PV_CHECK_MSG(ok(), "Result::value() on error: " << status().ToString());
    return std::get<T>(data_);
  }
  T&& value() && {
    PV_CHECK_MSG(ok(), "Result::value() on error: " << status().ToString());
    return std::get<T>(std::move(data_));
  }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  std::variant<T, Status> data_;
};

}  // namespace posevote::util

// Returns early from a function returning Status or Result<T> when `expr` is not OK.
#define PV_RETURN_IF_ERROR(expr)                        \
  do {                                                  \
    ::posevote::util::Status pv_status_ = (expr);       \
    if (!pv_status_.ok()) return pv_status_;            \
  } while (false)
