#include "posevote/util/thread_policy.h"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <thread>

namespace posevote::util {
namespace {

constexpr const char* kDefaultWaitPolicy = "ACTIVE";
constexpr const char* kReexecMarker = "POSEVOTE_THREAD_POLICY_REEXEC";

// A positive integer, or 0 when the variable is unset or anything else.
int PositiveFromEnvironment(const char* name) {
  const char* value = std::getenv(name);
  if (value == nullptr || *value == '\0') return 0;
  char* end = nullptr;
  errno = 0;
  const long parsed = std::strtol(value, &end, 10);
  if (errno != 0 || end == value || *end != '\0' || parsed <= 0 || parsed > 4096) return 0;
  return static_cast<int>(parsed);
}

bool EnvironmentSays(const char* name, const char* value) {
  const char* set = std::getenv(name);
  return set != nullptr && std::strcmp(set, value) == 0;
}

}  // namespace

ThreadPolicy DefaultThreadPolicy(int hardware_threads) {
  // Measured on the 2-core machine (docs/benchmarks.md, "Thread policy"): torch's OpenMP team on
  // every core with its workers spinning between regions, OpenBLAS on one thread so that the two
  // pools never compete for the cores.
  ThreadPolicy policy;
  policy.torch_threads = std::max(1, hardware_threads);
  policy.blas_threads = 1;
  policy.omp_wait_policy = kDefaultWaitPolicy;
  return policy;
}

ThreadPolicy CurrentThreadPolicy(int requested_blas_threads) {
  ThreadPolicy policy = DefaultThreadPolicy(static_cast<int>(std::thread::hardware_concurrency()));
  // OMP_NUM_THREADS too: torchrun sets it to 1 for several processes per machine.
  for (const char* name : {"POSEVOTE_TORCH_THREADS", "OMP_NUM_THREADS"}) {
    if (const int torch = PositiveFromEnvironment(name); torch > 0) {
      policy.torch_threads = torch;
      policy.torch_source = name;
      break;
    }
  }
  if (requested_blas_threads > 0) {
    policy.blas_threads = requested_blas_threads;
    policy.blas_source = "requested";
  } else if (const int blas = PositiveFromEnvironment("POSEVOTE_THREADS"); blas > 0) {
    policy.blas_threads = blas;
    policy.blas_source = "POSEVOTE_THREADS";
  }
  const char* wait = std::getenv("OMP_WAIT_POLICY");
  if (wait == nullptr) {
    policy.omp_wait_policy.clear();
    policy.wait_source = "unset: libgomp's default; this process was not re-executed with the default";
  } else if (!(EnvironmentSays(kReexecMarker, "1") && std::strcmp(wait, kDefaultWaitPolicy) == 0)) {
    policy.omp_wait_policy = wait;
    policy.wait_source = "OMP_WAIT_POLICY";
  }
  return policy;
}

std::string DescribeThreadPolicy(const ThreadPolicy& policy) {
  return "torch " + std::to_string(policy.torch_threads) + " (" + policy.torch_source + "), OpenBLAS " +
         std::to_string(policy.blas_threads) + " (" + policy.blas_source + "), OMP_WAIT_POLICY " +
         (policy.omp_wait_policy.empty() ? std::string("unset") : policy.omp_wait_policy) + " (" +
         policy.wait_source + ")";
}

void ReexecForWaitPolicy(char** argv, std::string* error) {
  if (std::getenv("OMP_WAIT_POLICY") != nullptr || EnvironmentSays("POSEVOTE_REEXEC", "0") ||
      EnvironmentSays(kReexecMarker, "1")) {
    return;
  }
  if (::setenv("OMP_WAIT_POLICY", kDefaultWaitPolicy, 1) != 0 || ::setenv(kReexecMarker, "1", 1) != 0) {
    if (error != nullptr) *error = std::string("setenv: ") + std::strerror(errno);
    ::unsetenv("OMP_WAIT_POLICY");
    return;
  }
  ::execv("/proc/self/exe", argv);
  // Only reached when the exec failed: go on as started, with libgomp's default.
  if (error != nullptr) *error = std::string("execv /proc/self/exe: ") + std::strerror(errno);
  ::unsetenv("OMP_WAIT_POLICY");
  ::unsetenv(kReexecMarker);
}

}  // namespace posevote::util
