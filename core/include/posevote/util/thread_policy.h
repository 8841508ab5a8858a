// The thread policy of a posevote process: how many threads torch's intra-op pool (and OpenMP)
// and OpenBLAS use, and how their idle threads wait. The default was chosen by measurement on a
// quiet machine and beside a competing process (docs/blas.md, "The thread policy";
// docs/benchmarks.md, "Thread policy"): torch and OpenBLAS each on every core, libgomp's idle
// workers sleeping at once (OMP_WAIT_POLICY=PASSIVE) and OpenBLAS's after 2^20 cycles
// (OPENBLAS_THREAD_TIMEOUT=20), so that neither library's idle threads spin on the cores the
// other needs. Environment variables override each part:
//
//   POSEVOTE_TORCH_THREADS   torch intra-op threads and OpenMP max threads (else OMP_NUM_THREADS,
//                            which torchrun sets to 1 when it starts several processes per machine)
//   POSEVOTE_THREADS         OpenBLAS threads (a plugin's explicit count comes first)
//   OMP_WAIT_POLICY          libgomp's own variable, read once, when libgomp loads (before main)
//   OPENBLAS_THREAD_TIMEOUT  OpenBLAS's own variable (4-30: idle workers spin 2^N cycles), read
//                            once, when OpenBLAS loads
//   POSEVOTE_KEEP_LIBRARY_DEFAULTS=1  leave the two load-time variables to the libraries' own
//                            defaults where the environment does not set them
//
// The two load-time parts are put into the environment before any library loads: by
// posevote_apply_load_time_thread_policy, which every posevote executable runs from its
// .preinit_array (core/preinit/preinit_entry.cc), and by the Python package before it loads
// its extension.
#pragma once

#include <string>

namespace posevote::util {

inline constexpr const char* kDefaultOmpWaitPolicy = "PASSIVE";
inline constexpr const char* kDefaultOpenblasThreadTimeout = "20";

struct ThreadPolicy {
  int torch_threads = 1;         // torch intra-op threads = OpenMP max threads
  int blas_threads = 1;          // OpenBLAS threads
  std::string omp_wait_policy;   // OMP_WAIT_POLICY as the environment holds it, "" when unset
  std::string blas_timeout;      // OPENBLAS_THREAD_TIMEOUT as the environment holds it, "" when unset
  // Where each part comes from: the variable's name, "default", "requested" (blas) or, for the
  // load-time parts, "library default" (unset).
  std::string torch_source = "default";
  std::string blas_source = "default";
  std::string wait_source = "default";
  std::string timeout_source = "default";
};

// The default for a machine with `hardware_threads` hardware threads (at least 1).
ThreadPolicy DefaultThreadPolicy(int hardware_threads);

// The policy of this process: the default for std::thread::hardware_concurrency(), with every
// part the environment sets taken from it. `requested_blas_threads` > 0 (a plugin's
// `num_threads`) comes before POSEVOTE_THREADS. A variable that is not a positive integer is
// ignored. The wait part reports OMP_WAIT_POLICY as the environment holds it now (which is what
// libgomp read if nothing changed it since the process started).
ThreadPolicy CurrentThreadPolicy(int requested_blas_threads = 0);

// Where the environment (envp) does not set OMP_WAIT_POLICY or OPENBLAS_THREAD_TIMEOUT (and
// POSEVOTE_KEEP_LIBRARY_DEFAULTS is unset), starts the executable again (execve of
// /proc/self/exe, same arguments) with the defaults above added and POSEVOTE_LOAD_TIME_DEFAULTS
// naming them; otherwise returns. Meant for an executable's .preinit_array, before any shared
// library's initialiser (libc's included, so it reads envp, not environ, and allocates nothing).
// If the execve fails, the process goes on with the libraries' own defaults.
extern "C" void posevote_apply_load_time_thread_policy(int argc, char** argv, char** envp);

// One line for doctor and logs: "torch 2 (default), OpenBLAS 2 (default), OMP_WAIT_POLICY PASSIVE
// (default), OPENBLAS_THREAD_TIMEOUT 20 (default)".
std::string DescribeThreadPolicy(const ThreadPolicy& policy);

}  // namespace posevote::util
