// util::ConfigureAllocatorForLargeBuffers (util/allocator.h), which the frame preprocessing and
// the network forward rely on: afterwards a 20 MiB block comes from the heap instead of a fresh
// mmap. glibc marks an mmapped chunk with bit 1 (IS_MMAPPED) of the size word just before the
// block; with glibc's defaults a process's first 20 MiB block is mmapped (threshold 128 KiB).
#include "posevote/util/allocator.h"

#include <gtest/gtest.h>

#include <cstddef>
#include <cstdlib>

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

}  // namespace
}  // namespace posevote::util
