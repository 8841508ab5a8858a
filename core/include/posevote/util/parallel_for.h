// A dynamic parallel loop on plain std::threads (the preprocessing, the rasteriser, dataset
// scoring).
//
// Why not OpenMP: torch sets the process-wide OpenMP thread count to 1 on this machine class,
// and GCC's OpenMP runtime spins between parallel regions: in a profile of the preprocessing on
// the shared 2-core build machine its spin loops took 42 % of the samples. Here the caller works
// too and then blocks in join(), so nothing spins, and chunks are handed out dynamically, so a
// thread that is descheduled holds up the loop by at most the chunk it is working on.
#pragma once

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace posevote::util {

// Calls body(begin, end) for consecutive chunks [begin, end) of [0, n), at most `chunk` long, on
// min(num_threads, number of chunks) threads including the caller. Each chunk is one contiguous
// range handled by one thread, in increasing order within the call. body must be safe to run
// concurrently on disjoint ranges. An exception thrown by body on any thread (std::bad_alloc
// above all) stops the handing out of chunks, and the first one is rethrown in the caller after
// every thread has joined, instead of ending the process in std::terminate; a helper thread that
// cannot be started (std::system_error: no memory or no threads left) only leaves fewer threads.
template <typename Body>
void ParallelFor(int n, int chunk, int num_threads, const Body& body) {
  if (n <= 0) return;
  chunk = std::max(1, chunk);
  const int num_chunks = (n + chunk - 1) / chunk;
  const int threads = std::clamp(num_threads, 1, num_chunks);
  if (threads == 1) {
    body(0, n);
    return;
  }
  std::atomic<int> next{0};
  std::mutex failure_mutex;
  std::exception_ptr failure;
  auto work = [&]() noexcept {
    try {
      for (int begin = next.fetch_add(chunk); begin < n; begin = next.fetch_add(chunk)) {
        body(begin, std::min(n, begin + chunk));
      }
    } catch (...) {
      next.store(n);  // no more chunks for anyone
      const std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
    }
  };
  std::vector<std::thread> helpers;
  try {
    helpers.reserve(static_cast<std::size_t>(threads - 1));
    for (int t = 1; t < threads; ++t) helpers.emplace_back(work);
  } catch (const std::exception&) {
    // Fewer helpers: the caller and the ones started share the chunks.
  }
  work();
  for (std::thread& helper : helpers) helper.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace posevote::util
