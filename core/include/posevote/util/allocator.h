// Process-wide tuning of glibc's malloc for programs that allocate and free the same large
// buffers over and over (a network forward's activations, a frame's depth, xyz and normal maps).
//
// glibc serves blocks above its mmap threshold (dynamic, 128 KiB at start) with fresh mmaps and
// returns the top of the heap to the kernel once more than the trim threshold is free, so each
// repetition page-faults its buffers in again; on this VM a page fault is expensive (measured:
// DFTr-tiny's forward 167 → 87 ms CPU, one preprocessed 640×480 frame 75.8 → 43.1 ms CPU;
// docs/network.md, README). Fixing the thresholds keeps freed blocks in the heap for reuse:
// the resident size stays at the peak instead of shrinking between repetitions.
#pragma once

#include <cstddef>

namespace posevote::util {

// Sets M_MMAP_THRESHOLD to 32 MiB (the largest glibc accepts; bigger blocks are still mmapped)
// and M_TRIM_THRESHOLD to 512 MiB. Call early, from the main thread (mallopt is not meant to race
// with allocations). Idempotent. A no-op where the C library is not glibc.
void ConfigureAllocatorForLargeBuffers();

// The size from which glibc serves a block with a fresh mmap once ConfigureAllocatorForLargeBuffers
// has run (its M_MMAP_THRESHOLD): such a block is page-faulted in anew each time it is allocated.
inline constexpr std::size_t kFreshMmapBytes = std::size_t{32} << 20;

// Asks the kernel to back the whole 2 MiB pages inside [data, data + bytes) with transparent huge
// pages (madvise MADV_HUGEPAGE), so that a fresh block faults in 2 MiB at a time instead of 4 KiB:
// 512 times fewer page faults, each of them expensive on this VM (a full-size FFB6D forward's
// 78 MB activations at 480×640, DFTr's attention scores; docs/benchmarks.md, "Where the time
// goes"). The resident size does not grow: the pages are only those the block covers, and freeing
// the block unmaps them as before. Use it on blocks of at least kFreshMmapBytes (smaller ones come
// from the heap and are reused without new faults). A no-op where the kernel has no transparent
// huge pages or they are off (/sys/kernel/mm/transparent_hugepage/enabled: never), or off Linux.
void AdviseHugePages(void* data, std::size_t bytes);

}  // namespace posevote::util
