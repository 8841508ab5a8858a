// The thread policy of a posevote process: how many threads torch's intra-op pool (and OpenMP)
// and OpenBLAS use, and libgomp's wait policy. The default was chosen by measurement
// (docs/blas.md, "The thread policy"; docs/benchmarks.md, "Thread policy"): torch on every core,
// OpenBLAS on one, OMP_WAIT_POLICY=ACTIVE. Environment variables override each part:
//
//   POSEVOTE_TORCH_THREADS   torch intra-op threads and OpenMP max threads (else OMP_NUM_THREADS,
//                            which torchrun sets to 1 when it starts several processes per machine)
//   POSEVOTE_THREADS         OpenBLAS threads (a plugin's explicit count comes first)
//   OMP_WAIT_POLICY          libgomp's own variable, read once when libgomp loads
//
// libgomp reads OMP_WAIT_POLICY before main (it is loaded with the process), so a process whose
// environment lacks it applies the default by re-executing itself once with it set
// (ReexecForWaitPolicy); POSEVOTE_REEXEC=0 turns that off.
#pragma once

#include <string>

namespace posevote::util {

struct ThreadPolicy {
  int torch_threads = 1;         // torch intra-op threads = OpenMP max threads
  int blas_threads = 1;          // OpenBLAS threads
  std::string omp_wait_policy;   // what the policy wants libgomp to read: "ACTIVE", "PASSIVE", or "" (libgomp's default)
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

// One line for doctor and logs: "torch 2 (default), OpenBLAS 1 (default), OMP_WAIT_POLICY ACTIVE (default)".
std::string DescribeThreadPolicy(const ThreadPolicy& policy);

// When the default wait policy is not in effect because OMP_WAIT_POLICY is unset, sets it and
// re-executes /proc/self/exe with the same arguments, so that libgomp reads it as it loads; marks
// the environment (POSEVOTE_THREAD_POLICY_REEXEC=1) so that the new process does not do it again
// and reports the wait policy as the default's. Does nothing, and returns, when OMP_WAIT_POLICY is
// set, when POSEVOTE_REEXEC=0, or when the exec fails (the process then goes on with libgomp's
// default and `error` says why). Call it first thing in main, before any thread is started.
void ReexecForWaitPolicy(char** argv, std::string* error);

}  // namespace posevote::util
