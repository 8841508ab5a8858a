#include "posevote/util/thread_policy.h"

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <initializer_list>
#include <unistd.h>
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

// The load-time variables and the one naming those that posevote put into the environment (so
// that a process, and the processes it starts, report them as the default, not as the user's).
constexpr const char* kWaitVariable = "OMP_WAIT_POLICY";
constexpr const char* kTimeoutVariable = "OPENBLAS_THREAD_TIMEOUT";
constexpr const char* kLoadTimeMarker = "POSEVOTE_LOAD_TIME_DEFAULTS";

// Whether `entry` ("NAME=value") sets NAME; plain code, no libc state (the preinit entry runs before
// libc's own initialiser has set environ).
bool Sets(const char* entry, const char* name) {
  const std::size_t length = std::strlen(name);
  return std::strncmp(entry, name, length) == 0 && entry[length] == '=';
}

// The value of NAME in envp (nullptr when absent).
const char* Lookup(char** envp, const char* name) {
  for (char** e = envp; e != nullptr && *e != nullptr; ++e) {
    if (Sets(*e, name)) return *e + std::strlen(name) + 1;
  }
  return nullptr;
}

bool NonEmpty(const char* value) { return value != nullptr && *value != '\0'; }

// Appends `text` to the entry being written at `*end` (within `limit`); no allocation.
void Append(char** end, const char* limit, const char* text) {
  const std::size_t length = std::min<std::size_t>(std::strlen(text), static_cast<std::size_t>(limit - *end));
  std::memcpy(*end, text, length);
  *end += length;
}

// The source of a load-time part: "default" when posevote set it, the variable's name when the
// environment did, "library default" when it is unset.
std::string LoadTimeSource(const char* name, std::string* value) {
  const char* v = std::getenv(name);
  *value = v == nullptr ? "" : v;
  if (!NonEmpty(v)) return "library default";
  const char* marker = std::getenv(kLoadTimeMarker);
  return marker != nullptr && std::strstr(marker, name) != nullptr ? "default" : name;
}

}  // namespace

extern "C" void posevote_apply_load_time_thread_policy(int /*argc*/, char** argv, char** envp) {
  // The environment is read here from envp: at .preinit_array time libc has not yet set environ,
  // and what is set here could not survive its initialiser anyway. So a process started without
  // the variables starts itself again, once, with them added (the new image finds them set).
  if (envp == nullptr || argv == nullptr || NonEmpty(Lookup(envp, "POSEVOTE_KEEP_LIBRARY_DEFAULTS"))) return;
  const bool add_wait = !NonEmpty(Lookup(envp, kWaitVariable));
  const bool add_timeout = !NonEmpty(Lookup(envp, kTimeoutVariable));
  if (!add_wait && !add_timeout) return;
  // The added entries, written from the constants into static storage (no allocation this early).
  static char wait[64], timeout[64], marker[128];
  const auto write = [](char* entry, std::size_t size, std::initializer_list<const char*> parts) {
    char* end = entry;
    for (const char* part : parts) Append(&end, entry + size - 1, part);
    *end = '\0';
  };
  write(wait, sizeof wait, {kWaitVariable, "=", kDefaultOmpWaitPolicy});
  write(timeout, sizeof timeout, {kTimeoutVariable, "=", kDefaultOpenblasThreadTimeout});
  write(marker, sizeof marker,
        {kLoadTimeMarker, "=", add_wait ? kWaitVariable : "", add_wait && add_timeout ? "," : "",
         add_timeout ? kTimeoutVariable : ""});
  std::size_t count = 0;
  while (envp[count] != nullptr) ++count;
  if (count > 65536) return;
  char** fresh = static_cast<char**>(__builtin_alloca((count + 4) * sizeof(char*)));
  std::size_t n = 0;
  for (std::size_t i = 0; i < count; ++i) {
    if (!Sets(envp[i], kLoadTimeMarker)) fresh[n++] = envp[i];
  }
  if (add_wait) fresh[n++] = wait;
  if (add_timeout) fresh[n++] = timeout;
  fresh[n++] = marker;
  fresh[n] = nullptr;
  execve("/proc/self/exe", argv, fresh);  // returns only on failure: go on with the libraries' defaults
}

ThreadPolicy DefaultThreadPolicy(int hardware_threads) {
  // Measured on the quiet 2-core machine and beside a competing process (docs/benchmarks.md,
  // "Thread policy"): torch's own operators (oneDNN's convolutions among them) and OpenBLAS's GEMMs
  // each on every core, neither library's idle threads spinning (the load-time parts).
  ThreadPolicy policy;
  policy.torch_threads = std::max(1, hardware_threads);
  policy.blas_threads = std::max(1, hardware_threads);
  policy.omp_wait_policy = kDefaultOmpWaitPolicy;
  policy.blas_timeout = kDefaultOpenblasThreadTimeout;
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
  policy.wait_source = LoadTimeSource(kWaitVariable, &policy.omp_wait_policy);
  policy.timeout_source = LoadTimeSource(kTimeoutVariable, &policy.blas_timeout);
  return policy;
}

std::string DescribeThreadPolicy(const ThreadPolicy& policy) {
  return "torch " + std::to_string(policy.torch_threads) + " (" + policy.torch_source + "), OpenBLAS " +
         std::to_string(policy.blas_threads) + " (" + policy.blas_source + "), OMP_WAIT_POLICY " +
         (policy.omp_wait_policy.empty() ? std::string("unset: libgomp's default, spin a while then sleep")
                                         : policy.omp_wait_policy) +
         " (" + policy.wait_source + "), OPENBLAS_THREAD_TIMEOUT " +
         (policy.blas_timeout.empty() ? std::string("unset: OpenBLAS's default, spin 2^28 cycles")
                                      : policy.blas_timeout) +
         " (" + policy.timeout_source + ")";
}

}  // namespace posevote::util
