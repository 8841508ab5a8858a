// The torch runtime of a posevote process: thread counts, which BLAS torch's matmul binds to,
// and a matmul speed probe (for `posevote doctor`).
//
// Two traps on Debian 12 (see docs/blas.md): libtorch defaults to hardware_concurrency()/2
// intra-op threads (1 on a 2-core machine) and lowers OpenMP's max threads with it; and
// libceres pulls in ATLAS, whose serial sgemm_ torch may bind to. posevote links OpenBLAS
// first (so sgemm_ resolves there) and calls ConfigureTorchRuntime() at start-up.
#pragma once

#include <string>

namespace posevote::nn {

struct TorchRuntimeInfo {
  std::string torch_version;     // TORCH_VERSION as compiled
  std::string blas_library;      // file that provides sgemm_ in this process
  std::string blas_config;       // openblas_get_config() when OpenBLAS is in use, else ""
  int torch_intraop_threads = 0; // at::get_num_threads()
  int torch_interop_threads = 0; // at::get_num_interop_threads()
  int omp_max_threads = 0;       // omp_get_max_threads()
  int blas_threads = 0;          // openblas_get_num_threads(), 0 when unknown
  int hardware_threads = 0;      // std::thread::hardware_concurrency()
  bool cuda_available = false;
  std::string parallel_info;     // at::get_parallel_info(), multi-line
};

// Applies the process's thread policy (util/thread_policy.h, docs/blas.md): OpenBLAS's threads
// (`threads` if > 0, else POSEVOTE_THREADS, else every hardware thread) and torch's intra-op
// threads and OpenMP's max threads (POSEVOTE_TORCH_THREADS, else OMP_NUM_THREADS, else 1). The
// GEMMs of convolutions, linear layers and attention, where a forward's time goes, so run on
// every core; torch's OpenMP teams would take the cores from OpenBLAS, since libgomp's idle workers
// busy-wait after every parallel region (docs/benchmarks.md, "Thread policy", has the
// measurements). Also calls util::ConfigureAllocatorForLargeBuffers() (glibc keeps freed blocks
// for reuse), which halves the forward's CPU time here, and wraps torch's CPU allocator so that
// blocks of util::kFreshMmapBytes or more get transparent huge pages (util::AdviseHugePages).
// Call once, early, from the main thread.
// Returns OpenBLAS's thread count.
int ConfigureTorchRuntime(int threads = 0);

TorchRuntimeInfo QueryTorchRuntime();

// GFLOP/s of an n×n float32 torch::matmul (median of `repeats` timed runs after a warm-up).
double MeasureMatmulGflops(int n = 512, int repeats = 20);

// Why bfloat16 inference cannot run in this process, or "" when it can. It needs a CPU with
// AVX-512 BF16 (cpuid leaf 7 subleaf 1, EAX bit 5: VCVTNE2PS2BF16, VDPBF16PS), which oneDNN's
// native bfloat16 convolutions and matrix products use (elsewhere torch emulates bfloat16, slower
// than float32), and a torch with oneDNN enabled (at::hasMKLDNN(), userEnabledMkldnn()). The
// environment variable POSEVOTE_ASSUME_NO_BF16=1 makes it answer as on a CPU without AVX-512
// BF16 (the test hook of the refusal path). The reason names what is missing and the check.
std::string Bf16Unavailable();

// While alive, torch's CPU autocast runs on the calling thread in bfloat16 when `enabled`:
// convolutions, linear layers and matrix products (attention included) in bfloat16, the rest
// (BatchNorm, softmax, reductions, index gathers) as autocast's CPU policy says. Autocast state is
// thread-local; the previous state is restored, and the cast-weight cache cleared when the
// outermost guard ends. Inference only (predictor/learned precision: bf16).
class ScopedBf16Autocast {
 public:
  explicit ScopedBf16Autocast(bool enabled);
  ~ScopedBf16Autocast();
  ScopedBf16Autocast(const ScopedBf16Autocast&) = delete;
  ScopedBf16Autocast& operator=(const ScopedBf16Autocast&) = delete;

 private:
  bool enabled_;
  bool was_enabled_ = false;
  int previous_dtype_ = 0;  // at::ScalarType, kept as int so this header needs no torch
};

}  // namespace posevote::nn
