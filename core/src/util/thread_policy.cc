#include "posevote/util/thread_policy.h"

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <thread>

namespace posevote::util {
namespace {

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

}  // namespace

ThreadPolicy DefaultThreadPolicy(int hardware_threads) {
  // Measured on the quiet 2-core machine (docs/benchmarks.md, "Thread policy"): the GEMMs of
  // convolutions, linear layers and attention on every core through OpenBLAS, torch's own
  // operators on one thread (its OpenMP workers would spin and take the cores from OpenBLAS's).
  ThreadPolicy policy;
  policy.torch_threads = 1;
  policy.blas_threads = std::max(1, hardware_threads);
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
  if (const char* wait = std::getenv("OMP_WAIT_POLICY"); wait != nullptr) {
    policy.omp_wait_policy = wait;
    policy.wait_source = "OMP_WAIT_POLICY";
  }
  return policy;
}

std::string DescribeThreadPolicy(const ThreadPolicy& policy) {
  return "torch " + std::to_string(policy.torch_threads) + " (" + policy.torch_source + "), OpenBLAS " +
         std::to_string(policy.blas_threads) + " (" + policy.blas_source + "), OMP_WAIT_POLICY " +
         (policy.omp_wait_policy.empty() ? std::string("unset: libgomp's default, spin a while then sleep")
                                         : policy.omp_wait_policy) +
         " (" + policy.wait_source + ")";
}

}  // namespace posevote::util
