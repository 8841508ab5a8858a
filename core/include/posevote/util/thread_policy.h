// The thread policy of a posevote process: how many threads torch's intra-op pool (and OpenMP)
// and OpenBLAS use. The default was chosen by measurement on a quiet machine (docs/blas.md, "The
// thread policy"; docs/benchmarks.md, "Thread policy"): torch on one thread, OpenBLAS on every
// core, libgomp's own wait policy. Environment variables override each part:
//
//   POSEVOTE_TORCH_THREADS   torch intra-op threads and OpenMP max threads (else OMP_NUM_THREADS,
//                            which torchrun sets to 1 when it starts several processes per machine)
//   POSEVOTE_THREADS         OpenBLAS threads (a plugin's explicit count comes first)
//   OMP_WAIT_POLICY          libgomp's own variable, read once, when libgomp loads (before main)
#pragma once

#include <string>

namespace posevote::util {

struct ThreadPolicy {
  int torch_threads = 1;         // torch intra-op threads = OpenMP max threads
  int blas_threads = 1;          // OpenBLAS threads
  std::string omp_wait_policy;   // OMP_WAIT_POLICY as the environment holds it, "" when unset
  // Where each part comes from: the variable's name, "default", or (blas) "requested".
  std::string torch_source = "default";
  std::string blas_source = "default";
  std::string wait_source = "default";
};

// The default for a machine with `hardware_threads` hardware threads (at least 1).
ThreadPolicy DefaultThreadPolicy(int hardware_threads);

// The policy of this process: the default for std::thread::hardware_concurrency(), with every
// part the environment sets taken from it. `requested_blas_threads` > 0 (a plugin's
// `num_threads`) comes before POSEVOTE_THREADS. A variable that is not a positive integer is
// ignored. The wait part reports OMP_WAIT_POLICY as the environment holds it now (which is what
// libgomp read if nothing changed it since the process started).
ThreadPolicy CurrentThreadPolicy(int requested_blas_threads = 0);

// One line for doctor and logs: "torch 1 (default), OpenBLAS 2 (default), OMP_WAIT_POLICY unset (default)".
std::string DescribeThreadPolicy(const ThreadPolicy& policy);

}  // namespace posevote::util
