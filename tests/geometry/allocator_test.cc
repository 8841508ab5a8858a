// util::ConfigureAllocatorForLargeBuffers (util/allocator.h), which the frame preprocessing and
// the network forward rely on: afterwards a 20 MiB block comes from the heap instead of a fresh
// mmap. glibc marks an mmapped chunk with bit 1 (IS_MMAPPED) of the size word just before the
// block; with glibc's defaults a process's first 20 MiB block is mmapped (threshold 128 KiB).
#include "posevote/util/allocator.h"

#include <gtest/gtest.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

namespace posevote::util {
namespace {

TEST(Allocator, LargeBlocksComeFromTheHeapAfterConfiguring) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "a sanitizer's malloc replaces glibc's (no glibc chunk header to read)";
#elif defined(__GLIBC__)
  ConfigureAllocatorForLargeBuffers();
  void* volatile block = std::malloc(std::size_t{20} << 20);
  ASSERT_NE(block, nullptr);
  const std::size_t size_word = static_cast<const std::size_t*>(block)[-1];
  EXPECT_EQ(size_word & 2u, 0u) << "the block was mmapped";
  std::free(block);
#else
  GTEST_SKIP() << "glibc only";
#endif
}

#if defined(__linux__)
// The "THPeligible" flag of the mapping of /proc/self/smaps that contains `address` (-1: not found).
int ThpEligible(const void* address) {
  std::ifstream smaps("/proc/self/smaps");
  const auto target = reinterpret_cast<std::uintptr_t>(address);
  std::string line;
  bool inside = false;
  while (std::getline(smaps, line)) {
    std::uintptr_t begin = 0, end = 0;
    char dash = 0;
    std::istringstream header(line);
    if (header >> std::hex >> begin >> dash >> end && dash == '-' && line.find(':') > line.find(' ')) {
      inside = begin <= target && target < end;
    } else if (inside && line.rfind("THPeligible:", 0) == 0) {
      return std::stoi(line.substr(12));
    }
  }
  return -1;
}

std::string ThpMode() {
  std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string mode;
  std::getline(in, mode);
  return mode;
}
#endif

TEST(Allocator, AdviseHugePagesMakesAFreshBlockHugePageEligible) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "a sanitizer's malloc replaces glibc's";
#elif defined(__linux__)
  const std::string mode = ThpMode();
  if (mode.find("[madvise]") == std::string::npos && mode.find("[always]") == std::string::npos) {
    GTEST_SKIP() << "transparent huge pages are off here: '" << mode << "'";
  }
  ConfigureAllocatorForLargeBuffers();
  const std::size_t bytes = kFreshMmapBytes + (std::size_t{8} << 20);  // mmapped by glibc
  auto* block = static_cast<char*>(std::malloc(bytes));
  ASSERT_NE(block, nullptr);
  char* const middle = block + bytes / 2;
  if (mode.find("[madvise]") != std::string::npos) EXPECT_EQ(ThpEligible(middle), 0) << "eligible before the advice";
  AdviseHugePages(block, bytes);
  EXPECT_EQ(ThpEligible(middle), 1);
  EXPECT_EQ(ThpEligible(block + 100), mode.find("[always]") != std::string::npos ? 1 : 0)
      << "the partial huge page at the block's start is left alone";
  std::memset(block, 1, bytes);  // the block works as before
  EXPECT_EQ(middle[0], 1);
  std::free(block);
  AdviseHugePages(nullptr, bytes);  // nothing to advise: no call
#else
  GTEST_SKIP() << "Linux only";
#endif
}

}  // namespace
}  // namespace posevote::util
