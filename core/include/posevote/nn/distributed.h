// Process groups over PyTorch's c10d (issue 19; docs/scale-out.md): the rendezvous through a
// TCPStore hosted by rank 0, the Gloo process group on CPU, and the few collectives posevote
// needs (data-parallel training in nn/trainer.h, sharded evaluation in the apps).
//
//   who joins:  the torchrun environment (WORLD_SIZE, RANK, LOCAL_RANK, MASTER_ADDR, MASTER_PORT)
//               or `--dist-url tcp://HOST:PORT --world-size N --rank R` (ResolveDistributed);
//               neither, or a world of one process: no group, the command runs alone;
//   backend:    gloo (CPU); nccl needs a LibTorch built with CUDA and NCCL, which this build's
//               (Debian's, CPU only) is not: a clear error, as `auto` picks gloo here;
//   faults:     every phase is bounded by --dist-timeout (rendezvous, connect, each collective)
//               and its error names this rank, the phase and, where known, the rank missing;
//               ShareFromRoot and GatherToRoot wait for a rank without that bound while it lives
//               (rank 0 validating, a slower shard): every rank's heartbeat thread counts a store
//               key up twice a second, and a rank silent for --dist-timeout is named as dead.
//
// The header is torch-free (forward declarations only): the c10d headers stay in one TU.
// Thread-safety: a ProcessGroup is used by one thread (collectives are issued in the same order on
// every rank, as c10d requires).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "posevote/util/status.h"

namespace at {
class Tensor;
}  // namespace at
namespace torch::nn {
class Module;
}  // namespace torch::nn

namespace posevote::nn {

// What the command line says (empty / -1 = not given).
struct DistributedFlags {
  std::string url;             // --dist-url: tcp://HOST:PORT or env:// (MASTER_ADDR / MASTER_PORT)
  int world_size = -1;         // --world-size
  int rank = -1;               // --rank
  std::string backend = "auto";  // --dist-backend: auto | gloo | nccl
  double timeout_s = 300;      // --dist-timeout
};

struct DistributedOptions {
  std::string host;            // rank 0's address (the TCPStore)
  int port = 0;
  int world_size = 1;
  int rank = 0;
  int local_rank = 0;          // LOCAL_RANK (torchrun; else the rank): the device index with CUDA
  std::string backend = "gloo";
  std::chrono::milliseconds timeout{300000};
};

// The group to join, from `flags` and the environment (`getenv`, std::getenv by default):
// --dist-url first, else WORLD_SIZE/RANK/MASTER_ADDR/MASTER_PORT; nullopt = run alone (nothing
// set, or a world size of 1). kInvalidArgument (a usage error) names the flag or variable: a
// malformed URL or port, a rank outside 0..N-1, a missing variable, a backend this build lacks.
util::Result<std::optional<DistributedOptions>> ResolveDistributed(
    const DistributedFlags& flags, const std::function<const char*(const char*)>& getenv = {});

class ProcessGroup {
 public:
  // Rendezvous and connection, both within options.timeout. Sets SIGPIPE to be ignored in this
  // process (a dead peer's socket is then an error to report). Errors (kFailedPrecondition): the
  // port already in use on rank 0, rank 0 never answering, ranks that never arrive (named), a
  // rank that joined twice, the Gloo connection failing.
  static util::Result<std::unique_ptr<ProcessGroup>> Create(const DistributedOptions& options);
  ~ProcessGroup();

  int rank() const;
  int world_size() const;
  bool is_root() const { return rank() == 0; }
  const DistributedOptions& options() const;

  // Every parameter and buffer of `module` (in modules()' order) set to rank 0's values.
  util::Status BroadcastModule(torch::nn::Module& module, const std::string& phase);
  // The gradients of `parameters` replaced by their mean over the ranks, in buckets of up to
  // `bucket_bytes` flattened bytes (DDP's bucket_cap_mb, 25 MiB), all in flight at once. An
  // undefined gradient counts as zeros (DDP's unused parameter); it is defined afterwards.
  util::Status AllReduceMeanGradients(const std::vector<at::Tensor>& parameters, const std::string& phase,
                                      std::int64_t bucket_bytes = 25 << 20);
  // `values` (float64, any shape) summed over the ranks, in place.
  util::Status AllReduceSum(at::Tensor& values, const std::string& phase);
  // Rank 0's value (a payload or an error) on every rank: rank 0 passes its result, the others
  // anything (ignored). An error of rank 0 comes back on every rank, prefixed "rank 0: ". Rank 0
  // returns once every rank has the value (its process hosts the store and may end next).
  util::Result<std::string> ShareFromRoot(const util::Result<std::string>& root_value, const std::string& phase);
  // Every rank's bytes on rank 0 (in rank order; empty elsewhere), through the store; rank 0
  // waits for each rank as long as it lives.
  util::Result<std::vector<std::string>> GatherToRoot(const std::string& mine, const std::string& phase);
  util::Status Barrier(const std::string& phase);

  // What AllReduceMeanGradients cost so far (train reports it; docs/scale-out.md).
  struct GradientStats {
    std::int64_t calls = 0;
    std::int64_t bytes = 0;    // per call and rank: the flattened gradients
    int buckets = 0;           // per call
    double seconds = 0;        // wall time over all calls (flatten, all-reduce, copy back)
  };
  const GradientStats& gradient_stats() const;

 private:
  struct Impl;
  explicit ProcessGroup(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// torch's DistributedSampler (drop_last=False) over an epoch's `order`: padded with its first
// elements to a multiple of `world_size` (cyclically, when the padding exceeds the list), rank
// r takes positions r, r + N, r + 2N, ... Returned as positions into the padded order (the
// global position of each sample: its seeds are functions of it, not of the rank); the element
// is padded[p] = order[p % order.size()].
std::vector<std::size_t> ShardPositions(std::size_t size, int world_size, int rank);

// A TCP port free on 127.0.0.1 at the time of the call (the kernel's pick), for a group of
// processes on one machine (tests, benchmarks); -1 when no socket can be bound.
int FreeLoopbackPort();

}  // namespace posevote::nn
