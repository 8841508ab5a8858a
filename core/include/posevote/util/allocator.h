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

namespace posevote::util {

// Sets M_MMAP_THRESHOLD to 32 MiB (the largest glibc accepts; bigger blocks are still mmapped)
// and M_TRIM_THRESHOLD to 512 MiB. Call early, from the main thread (mallopt is not meant to race
// with allocations). Idempotent. A no-op where the C library is not glibc.
void ConfigureAllocatorForLargeBuffers();

}  // namespace posevote::util
