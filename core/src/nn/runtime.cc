#include "posevote/nn/runtime.h"

#include <dlfcn.h>
#include <omp.h>

#include <ATen/ATen.h>
#include <ATen/autocast_mode.h>
#include <cpuid.h>
#include <ATen/Parallel.h>
#include <c10/core/CPUAllocator.h>
#include <torch/version.h>

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "posevote/util/allocator.h"
#include "posevote/util/strings.h"
#include "posevote/util/thread_policy.h"

namespace posevote::nn {

namespace {
using OpenblasSetThreads = void (*)(int);
using OpenblasGetThreads = int (*)();
using OpenblasGetConfig = char* (*)();

template <typename Fn>
Fn LookupSymbol(const char* name) {
  return reinterpret_cast<Fn>(dlsym(RTLD_DEFAULT, name));
}

// torch's CPU allocator with transparent huge pages for the blocks glibc mmaps afresh each time
// (util::AdviseHugePages): everything else, the deleter included, is the default allocator's.
class HugePageCpuAllocator final : public c10::Allocator {
 public:
  explicit HugePageCpuAllocator(c10::Allocator* base) : base_(base) {}
  c10::DataPtr allocate(std::size_t bytes) const override {
    c10::DataPtr data = base_->allocate(bytes);
    if (bytes >= util::kFreshMmapBytes) util::AdviseHugePages(data.get(), bytes);
    return data;
  }
  c10::DeleterFnPtr raw_deleter() const override { return base_->raw_deleter(); }

 private:
  c10::Allocator* base_;
};

void InstallHugePageCpuAllocator() {
  static HugePageCpuAllocator* const allocator = [] {
    auto* wrapper = new HugePageCpuAllocator(c10::GetDefaultCPUAllocator());  // lives as long as the process
    c10::SetCPUAllocator(wrapper, /*priority=*/1);
    return wrapper;
  }();
  (void)allocator;
}
}  // namespace

int ConfigureTorchRuntime(int threads) {
  // The process's thread policy (util/thread_policy.h): OpenBLAS on every core, torch on one
  // thread, unless the environment or `threads` say otherwise.
  const util::ThreadPolicy policy = util::CurrentThreadPolicy(threads);
  at::set_num_threads(policy.torch_threads);
  omp_set_num_threads(policy.torch_threads);
  threads = policy.blas_threads;
  if (auto set_blas = LookupSymbol<OpenblasSetThreads>("openblas_set_num_threads")) set_blas(threads);
  // Every forward allocates the same activations again: keep freed blocks for reuse instead of
  // page-faulting fresh mmaps in (≈ 45 % of DFTr-tiny's CPU time on this VM).
  util::ConfigureAllocatorForLargeBuffers();
  // The blocks still mmapped afresh (≥ 32 MiB: FFB6D's 480×640 activations, DFTr's attention
  // scores) fault in 2 MiB at a time instead of 4 KiB (docs/benchmarks.md, "Where the time goes").
  InstallHugePageCpuAllocator();
  return threads;
}

TorchRuntimeInfo QueryTorchRuntime() {
  TorchRuntimeInfo info;
  info.torch_version = TORCH_VERSION;
  Dl_info dl{};
  if (void* sgemm = dlsym(RTLD_DEFAULT, "sgemm_"); sgemm != nullptr && dladdr(sgemm, &dl) != 0 && dl.dli_fname) {
    info.blas_library = dl.dli_fname;
  } else {
    info.blas_library = "<not found>";
  }
  if (auto get_config = LookupSymbol<OpenblasGetConfig>("openblas_get_config")) info.blas_config = get_config();
  if (auto get_threads = LookupSymbol<OpenblasGetThreads>("openblas_get_num_threads")) info.blas_threads = get_threads();
  info.torch_intraop_threads = at::get_num_threads();
  info.torch_interop_threads = at::get_num_interop_threads();
  info.omp_max_threads = omp_get_max_threads();
  info.hardware_threads = static_cast<int>(std::thread::hardware_concurrency());
  info.cuda_available = at::hasCUDA();
  info.parallel_info = at::get_parallel_info();
  return info;
}

double MeasureMatmulGflops(int n, int repeats) {
  at::NoGradGuard no_grad;
  const at::Tensor a = at::rand({n, n}, at::kFloat);
  const at::Tensor b = at::rand({n, n}, at::kFloat);
  at::Tensor c = at::matmul(a, b);  // warm-up (thread pools, page faults)
  std::vector<double> seconds;
  for (int i = 0; i < std::max(1, repeats); ++i) {
    const auto start = std::chrono::steady_clock::now();
    c = at::matmul(a, b);
    seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  std::nth_element(seconds.begin(), seconds.begin() + seconds.size() / 2, seconds.end());
  const double median = seconds[seconds.size() / 2];
  return 2.0 * n * n * static_cast<double>(n) / median / 1e9;
}

std::string Bf16Unavailable() {
  const bool forced = util::EnvironmentSwitch("POSEVOTE_ASSUME_NO_BF16");
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  const bool has_leaf = __get_cpuid_count(7, 1, &eax, &ebx, &ecx, &edx) != 0;
  if (forced || !has_leaf || (eax & (1u << 5)) == 0) {
    return std::string("this CPU has no AVX-512 BF16 (cpuid leaf 7.1 EAX bit 5; `grep avx512_bf16 /proc/cpuinfo`") +
           (forced ? "; POSEVOTE_ASSUME_NO_BF16 is set" : "") + ")";
  }
  if (!at::hasMKLDNN()) return "this torch is built without oneDNN (at::hasMKLDNN() is false)";
  if (!at::globalContext().userEnabledMkldnn()) return "oneDNN is disabled in this process (torch.backends.mkldnn.enabled)";
  return "";
}

ScopedBf16Autocast::ScopedBf16Autocast(bool enabled) : enabled_(enabled) {
  if (!enabled_) return;
  was_enabled_ = at::autocast::is_cpu_enabled();
  previous_dtype_ = static_cast<int>(at::autocast::get_autocast_cpu_dtype());
  at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
  at::autocast::set_cpu_enabled(true);
  at::autocast::increment_nesting();
}

ScopedBf16Autocast::~ScopedBf16Autocast() {
  if (!enabled_) return;
  if (at::autocast::decrement_nesting() == 0) at::autocast::clear_cache();
  at::autocast::set_cpu_enabled(was_enabled_);
  at::autocast::set_autocast_cpu_dtype(static_cast<at::ScalarType>(previous_dtype_));
}

}  // namespace posevote::nn
