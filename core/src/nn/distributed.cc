#include "posevote/nn/distributed.h"

#include <torch/torch.h>
// Debian's libtorch is built with Gloo (libtorch_cpu exports ProcessGroupGloo); the header guards
// the class with USE_C10D_GLOO, which Torch's CMake package defines; this keeps it without that.
#ifndef USE_C10D_GLOO
#define USE_C10D_GLOO 1
#endif
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <algorithm>
#include <condition_variable>
#include <mutex>
#include <map>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <thread>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

namespace posevote::nn {

namespace {

util::Status Usage(const std::string& what) { return util::InvalidArgument(what); }

// A whole decimal number in [lo, hi], or nullopt.
std::optional<long> ParseInt(const std::string& text, long lo, long hi) {
  if (text.empty()) return std::nullopt;
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(text.c_str(), &end, 10);
  if (errno != 0 || end == nullptr || *end != '\0' || v < lo || v > hi) return std::nullopt;
  return v;
}

std::string Seconds(std::chrono::milliseconds ms) {
  std::ostringstream os;
  os << static_cast<double>(ms.count()) / 1000.0 << " s";
  return os.str();
}

bool IsLoopback(const std::string& host) { return host == "localhost" || host.rfind("127.", 0) == 0 || host == "::1"; }

}  // namespace

util::Result<std::optional<DistributedOptions>> ResolveDistributed(
    const DistributedFlags& flags, const std::function<const char*(const char*)>& getenv_fn) {
  const auto env = [&](const char* name) -> std::string {
    const char* v = getenv_fn ? getenv_fn(name) : std::getenv(name);
    return v == nullptr ? std::string() : std::string(v);
  };
  DistributedOptions o;
  if (flags.backend == "auto" || flags.backend == "gloo") {
    o.backend = "gloo";
  } else if (flags.backend == "nccl") {
    return Usage("--dist-backend nccl: this LibTorch has no CUDA/NCCL (a CPU build); use --dist-backend gloo");
  } else {
    return Usage("--dist-backend: expected auto, gloo or nccl, got '" + flags.backend + "'");
  }
  if (!(flags.timeout_s > 0) || flags.timeout_s > 86400 * 7) {
    return Usage("--dist-timeout: expected seconds in (0, 604800], got " + std::to_string(flags.timeout_s));
  }
  o.timeout = std::chrono::milliseconds(static_cast<std::int64_t>(flags.timeout_s * 1000.0));

  // Where the world size and rank come from: the flags, else the environment.
  const auto pick = [&](int flag, const char* flag_name, const char* var) -> util::Result<int> {
    if (flag >= 0) return flag;
    const std::string v = env(var);
    if (v.empty()) return Usage(std::string(flag_name) + " (or " + var + ") is needed to join a process group");
    const auto n = ParseInt(v, 0, 1 << 20);
    if (!n) return Usage(std::string(var) + ": expected a whole number >= 0, got '" + v + "'");
    return static_cast<int>(*n);
  };
  std::string host, port;
  if (!flags.url.empty() && flags.url != "env://") {
    const std::string prefix = "tcp://";
    if (flags.url.rfind(prefix, 0) != 0) {
      return Usage("--dist-url: expected tcp://HOST:PORT or env://, got '" + flags.url + "'");
    }
    const std::string rest = flags.url.substr(prefix.size());
    const std::size_t colon = rest.rfind(':');
    if (colon == std::string::npos || colon == 0) {
      return Usage("--dist-url: expected tcp://HOST:PORT, got '" + flags.url + "' (no port)");
    }
    host = rest.substr(0, colon);
    if (host.size() > 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
    port = rest.substr(colon + 1);
  } else if (!flags.url.empty() || !env("WORLD_SIZE").empty() || flags.world_size >= 0) {
    host = env("MASTER_ADDR");
    port = env("MASTER_PORT");
    if (host.empty()) return Usage("MASTER_ADDR is not set (torchrun sets it; or pass --dist-url tcp://HOST:PORT)");
    if (port.empty()) return Usage("MASTER_PORT is not set (torchrun sets it; or pass --dist-url tcp://HOST:PORT)");
  } else {
    if (flags.rank >= 0) return Usage("--rank needs --world-size and --dist-url (or the torchrun environment)");
    return std::optional<DistributedOptions>();  // alone
  }
  const auto p = ParseInt(port, 1, 65535);
  if (!p) return Usage("port: expected 1..65535, got '" + port + "'");
  o.host = host;
  o.port = static_cast<int>(*p);
  auto world = pick(flags.world_size, "--world-size", "WORLD_SIZE");
  if (!world.ok()) return world.status();
  if (world.value() < 1) return Usage("world size: expected >= 1, got " + std::to_string(world.value()));
  o.world_size = world.value();
  if (o.world_size == 1 && flags.rank < 0 && env("RANK").empty()) return std::optional<DistributedOptions>();
  auto rank = pick(flags.rank, "--rank", "RANK");
  if (!rank.ok()) return rank.status();
  if (rank.value() >= o.world_size) {
    return Usage("rank " + std::to_string(rank.value()) + " is outside 0.." + std::to_string(o.world_size - 1) +
                 " (world size " + std::to_string(o.world_size) + ")");
  }
  o.rank = rank.value();
  o.local_rank = o.rank;
  if (const std::string lr = env("LOCAL_RANK"); !lr.empty()) {
    const auto l = ParseInt(lr, 0, 1 << 20);
    if (!l) return Usage("LOCAL_RANK: expected a whole number >= 0, got '" + lr + "'");
    o.local_rank = static_cast<int>(*l);
  }
  if (o.world_size == 1) return std::optional<DistributedOptions>();  // a world of one: alone
  return std::optional<DistributedOptions>(o);
}

std::vector<std::size_t> ShardPositions(std::size_t size, int world_size, int rank) {
  const std::size_t w = static_cast<std::size_t>(std::max(1, world_size));
  const std::size_t per_rank = (size + w - 1) / w;  // ceil: padded to per_rank·w
  std::vector<std::size_t> positions;
  positions.reserve(per_rank);
  for (std::size_t i = 0; i < per_rank; ++i) positions.push_back(static_cast<std::size_t>(rank) + i * w);
  return positions;
}

int FreeLoopbackPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof(addr);
  const bool ok = ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0;
  ::close(fd);
  return ok ? ntohs(addr.sin_port) : -1;
}

// ---- ProcessGroup --------------------------------------------------------------------------

struct ProcessGroup::Impl {
  DistributedOptions options;
  c10::intrusive_ptr<c10d::TCPStore> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
  std::int64_t sequence = 0;  // store keys of ShareFromRoot / GatherToRoot, the same on every rank
  GradientStats gradient_stats;
  // Heartbeat: a thread with its own store connection counts posevote/alive/RANK up every
  // kBeat, so that a rank waiting for another without a bound (rank 0 validating, a slower
  // shard) can tell a busy rank from a dead or stopped one.
  static constexpr std::chrono::milliseconds kBeat{500};
  std::thread heartbeat;
  std::mutex mu;
  std::condition_variable cv;
  bool stop = false;

  ~Impl() {
    {
      std::lock_guard<std::mutex> lock(mu);
      stop = true;
    }
    cv.notify_all();
    if (heartbeat.joinable()) heartbeat.join();
  }
  void StartHeartbeat() {
    c10d::TCPStoreOptions so;
    so.port = static_cast<std::uint16_t>(options.port);
    so.isServer = false;
    so.waitWorkers = false;
    so.timeout = options.timeout;
    auto client = c10::make_intrusive<c10d::TCPStore>(options.host, so);
    const std::string key = "posevote/alive/" + std::to_string(options.rank);
    heartbeat = std::thread([this, client, key] {
      std::unique_lock<std::mutex> lock(mu);
      while (!stop) {
        try {
          client->add(key, 1);
        } catch (const std::exception&) {
          return;  // the store is gone (rank 0 ended): the waits notice that themselves
        }
        cv.wait_for(lock, kBeat, [this] { return stop; });
      }
    });
  }
  // Waits until `key` exists, as long as rank `from` shows signs of life; kFailedPrecondition
  // once it has not for --dist-timeout, or when the store is gone.
  util::Status WaitFor(const std::string& key, int from, const std::string& phase) {
    const std::string alive = "posevote/alive/" + std::to_string(from);
    std::int64_t beats = -1;
    auto last_seen = std::chrono::steady_clock::now();
    try {
      while (!store->check({key})) {
        const std::int64_t now_beats = store->add(alive, 0);
        const auto now = std::chrono::steady_clock::now();
        if (now_beats != beats) {
          beats = now_beats;
          last_seen = now;
        } else if (now - last_seen > options.timeout) {
          return util::FailedPrecondition(Where(phase) + ": rank " + std::to_string(from) +
                                          " has shown no sign of life for --dist-timeout " + Seconds(options.timeout) +
                                          " (its process died or hangs)");
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    } catch (const std::exception& e) {
      std::string what = e.what();
      if (const std::size_t nl = what.find("\nException raised from"); nl != std::string::npos) what.resize(nl);
      return util::FailedPrecondition(Where(phase) + ": rank 0 is gone (the store at " + options.host + ":" +
                                      std::to_string(options.port) + " closed: its process died) [c10d: " + what + "]");
    }
    return util::Status::Ok();
  }

  std::string Where(const std::string& phase) const {
    return "rank " + std::to_string(options.rank) + " of " + std::to_string(options.world_size) + ": " + phase;
  }
  // After a failed collective with more than two ranks: the other ranks that show no sign of
  // life for kSurvey (their heartbeat stands still and they have not reported a failure of their
  // own, as this rank does first). Empty when the store cannot tell (no heartbeats yet, or it
  // closed before every rank was looked at once).
  static constexpr std::chrono::milliseconds kSurvey{4 * kBeat};
  std::vector<int> SilentRanks() const {
    std::vector<int> silent;
    if (!heartbeat.joinable()) return silent;
    const auto alive = [](int r) { return "posevote/alive/" + std::to_string(r); };
    const auto failed = [](int r) { return "posevote/failed/" + std::to_string(r); };
    const int n = options.world_size;
    std::vector<std::int64_t> first(static_cast<std::size_t>(n), 0);
    std::vector<bool> seen(static_cast<std::size_t>(n), false);
    seen[static_cast<std::size_t>(options.rank)] = true;
    bool looked = false;
    try {
      store->set(failed(options.rank), std::vector<std::uint8_t>{1});
      for (int r = 0; r < n; ++r) {
        if (!seen[static_cast<std::size_t>(r)]) first[static_cast<std::size_t>(r)] = store->add(alive(r), 0);
      }
      looked = true;
      const auto deadline = std::chrono::steady_clock::now() + kSurvey;
      while (true) {
        bool all = true;
        for (int r = 0; r < n; ++r) {
          const std::size_t i = static_cast<std::size_t>(r);
          if (seen[i]) continue;
          seen[i] = store->check({failed(r)}) || store->add(alive(r), 0) != first[i];
          all = all && seen[i];
        }
        if (all || std::chrono::steady_clock::now() > deadline) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    } catch (const std::exception&) {
      if (!looked) return silent;  // the store is gone: rank 0's process ended (dead or done)
    }
    for (int r = 0; r < n; ++r) {
      if (!seen[static_cast<std::size_t>(r)]) silent.push_back(r);
    }
    return silent;
  }
  util::Status Failed(const std::string& phase, const std::exception& e) const {
    std::string what = e.what();
    if (const std::size_t nl = what.find("\nException raised from"); nl != std::string::npos) what.resize(nl);
    const bool timeout = what.find("imed out") != std::string::npos || what.find("imeout") != std::string::npos;
    // Which rank: with two, the other; with more, the ones whose heartbeat stopped.
    std::string who = "another rank";
    bool dead = false;
    if (options.world_size == 2) {
      who = "rank " + std::to_string(1 - options.rank);
    } else if (const std::vector<int> silent = SilentRanks(); !silent.empty()) {
      who = silent.size() > 1 ? "ranks " : "rank ";
      for (std::size_t i = 0; i < silent.size(); ++i) who += (i > 0 ? ", " : "") + std::to_string(silent[i]);
      dead = true;
    }
    const std::string plural = who.rfind("ranks ", 0) == 0 ? " are" : " is";
    std::string why;
    if (dead) {
      why = who + plural + " gone (no heartbeat for " + Seconds(kSurvey) + ": the process died, was stopped or lost the network)";
    } else if (timeout) {
      why = who + " did not take part within --dist-timeout " + Seconds(options.timeout);
    } else {
      why = who + plural + " gone (its process died or its connection closed)";
    }
    return util::FailedPrecondition(Where(phase) + ": " + why + " [c10d: " + what + "]");
  }
  util::Status Run(const std::string& phase, const std::function<void()>& body) const {
    try {
      body();
    } catch (const std::exception& e) {
      return Failed(phase, e);
    }
    return util::Status::Ok();
  }
};

ProcessGroup::ProcessGroup(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ProcessGroup::~ProcessGroup() = default;
int ProcessGroup::rank() const { return impl_->options.rank; }
int ProcessGroup::world_size() const { return impl_->options.world_size; }
const DistributedOptions& ProcessGroup::options() const { return impl_->options; }
const ProcessGroup::GradientStats& ProcessGroup::gradient_stats() const { return impl_->gradient_stats; }

util::Result<std::unique_ptr<ProcessGroup>> ProcessGroup::Create(const DistributedOptions& options) {
  // A write to a dead peer's socket must be an error (EPIPE), not SIGPIPE killing this process
  // before it can say which rank died (Python, torch's usual host, ignores SIGPIPE too).
  std::signal(SIGPIPE, SIG_IGN);
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  const std::string address = options.host + ":" + std::to_string(options.port);
  const auto where = [&](const std::string& phase) { return impl->Where(phase); };

  // Rendezvous: rank 0 hosts the store; the others connect (retrying within the timeout).
  c10d::TCPStoreOptions so;
  so.port = static_cast<std::uint16_t>(options.port);
  so.isServer = options.rank == 0;
  so.numWorkers = options.world_size;
  so.waitWorkers = false;  // arrivals are checked below, naming the missing ranks
  so.timeout = options.timeout;
  try {
    impl->store = c10::make_intrusive<c10d::TCPStore>(options.host, so);
  } catch (const std::exception& e) {
    std::string what = e.what();
    if (const std::size_t nl = what.find("\nException raised from"); nl != std::string::npos) what.resize(nl);
    if (options.rank == 0) {
      const bool in_use = what.find("in use") != std::string::npos || what.find("EADDRINUSE") != std::string::npos ||
                          what.find("errno: 98") != std::string::npos;
      return util::FailedPrecondition(where("rendezvous") + ": cannot host the store on " + address + ": " +
                                      (in_use ? "the port is already in use (another run? choose another MASTER_PORT / "
                                                "--dist-url port)"
                                              : "cannot listen") +
                                      " [c10d: " + what + "]");
    }
    return util::FailedPrecondition(where("rendezvous") + ": rank 0 (the store at " + address +
                                    ") did not answer within --dist-timeout " + Seconds(options.timeout) +
                                    " [c10d: " + what + "]");
  }
  const std::string me = "posevote/rank/" + std::to_string(options.rank);
  try {
    if (impl->store->add(me, 1) != 1) {
      return util::FailedPrecondition(where("rendezvous") + ": another process already joined as rank " +
                                      std::to_string(options.rank) + " (each rank must be given once)");
    }
    // Every rank waits until all have arrived; the ones missing at the deadline are named.
    const auto deadline = std::chrono::steady_clock::now() + options.timeout;
    std::vector<int> missing;
    while (true) {
      missing.clear();
      for (int r = 0; r < options.world_size; ++r) {
        if (!impl->store->check({"posevote/rank/" + std::to_string(r)})) missing.push_back(r);
      }
      if (missing.empty() || std::chrono::steady_clock::now() >= deadline) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    if (!missing.empty()) {
      std::string names;
      for (int r : missing) names += (names.empty() ? "" : ", ") + std::to_string(r);
      return util::FailedPrecondition(where("rendezvous") + ": rank" + (missing.size() > 1 ? "s " : " ") + names +
                                      " never arrived at " + address + " within --dist-timeout " +
                                      Seconds(options.timeout));
    }
  } catch (const std::exception& e) {
    return util::FailedPrecondition(where("rendezvous") + ": the store at " + address + " failed: " + e.what());
  }

  // The Gloo group: its own rendezvous through the store (prefixed, as torch's init_process_group).
  try {
    auto go = c10d::ProcessGroupGloo::Options::create(options.timeout);
    if (const char* ifname = std::getenv("GLOO_SOCKET_IFNAME"); ifname != nullptr && *ifname != '\0') {
      go->devices.push_back(c10d::ProcessGroupGloo::createDeviceForInterface(ifname));
    } else if (IsLoopback(options.host)) {
      go->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
    } else {
      go->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
    }
    go->threads = 2;
    auto prefixed = c10::make_intrusive<c10d::PrefixStore>("posevote/gloo", impl->store);
    impl->group = c10::make_intrusive<c10d::ProcessGroupGloo>(prefixed, options.rank, options.world_size, go);
  } catch (const std::exception& e) {
    return impl->Failed("connecting the Gloo group", e);
  }
  try {
    impl->StartHeartbeat();
  } catch (const std::exception& e) {
    return impl->Failed("starting the heartbeat", e);
  }
  return std::unique_ptr<ProcessGroup>(new ProcessGroup(std::move(impl)));
}

util::Status ProcessGroup::BroadcastModule(torch::nn::Module& module, const std::string& phase) {
  Impl& m = *impl_;
  return m.Run(phase, [&] {
    torch::NoGradGuard no_grad;
    std::vector<at::Tensor> tensors;
    for (const at::Tensor& p : module.parameters()) tensors.push_back(p);
    for (const at::Tensor& b : module.buffers()) tensors.push_back(b);
    if (tensors.empty()) return;
    // One flattened message per dtype (parameters are float, BatchNorm counters int64).
    std::map<c10::ScalarType, std::vector<at::Tensor>> by_type;
    for (const at::Tensor& t : tensors) by_type[t.scalar_type()].push_back(t);
    for (auto& [type, list] : by_type) {
      std::vector<at::Tensor> flat{torch::cat([&] {
        std::vector<at::Tensor> views;
        for (const at::Tensor& t : list) views.push_back(t.reshape({-1}));
        return views;
      }())};
      c10d::BroadcastOptions bo;
      bo.rootRank = 0;
      m.group->broadcast(flat, bo)->wait();
      std::int64_t offset = 0;
      for (at::Tensor& t : list) {
        t.copy_(flat[0].narrow(0, offset, t.numel()).view(t.sizes()));
        offset += t.numel();
      }
    }
  });
}

util::Status ProcessGroup::AllReduceMeanGradients(const std::vector<at::Tensor>& parameters, const std::string& phase,
                                                  std::int64_t bucket_bytes) {
  Impl& m = *impl_;
  const auto start = std::chrono::steady_clock::now();
  return m.Run(phase, [&] {
    torch::NoGradGuard no_grad;
    // Buckets in reverse parameter order (DDP's: the gradients backward finishes first), each of
    // one dtype and at most bucket_bytes (a larger tensor is a bucket of its own).
    std::vector<std::vector<at::Tensor>> buckets;
    std::int64_t filled = 0;
    for (auto it = parameters.rbegin(); it != parameters.rend(); ++it) {
      at::Tensor p = *it;
      if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
      const at::Tensor& g = p.grad();
      const std::int64_t bytes = g.numel() * static_cast<std::int64_t>(g.element_size());
      if (buckets.empty() || filled + bytes > bucket_bytes ||
          buckets.back().front().scalar_type() != g.scalar_type()) {
        buckets.emplace_back();
        filled = 0;
      }
      buckets.back().push_back(g);
      filled += bytes;
    }
    std::vector<std::vector<at::Tensor>> flats;
    std::vector<c10::intrusive_ptr<c10d::Work>> works;
    std::int64_t total = 0;
    for (const auto& bucket : buckets) {
      std::vector<at::Tensor> views;
      for (const at::Tensor& g : bucket) views.push_back(g.reshape({-1}));
      flats.push_back({torch::cat(views)});
      total += flats.back()[0].numel() * static_cast<std::int64_t>(flats.back()[0].element_size());
      works.push_back(m.group->allreduce(flats.back()));
    }
    const double inv = 1.0 / static_cast<double>(m.options.world_size);
    for (std::size_t i = 0; i < buckets.size(); ++i) {
      works[i]->wait();
      at::Tensor flat = flats[i][0].mul_(inv);
      std::int64_t offset = 0;
      for (const at::Tensor& g : buckets[i]) {
        at::Tensor target = g;
        target.copy_(flat.narrow(0, offset, g.numel()).view(g.sizes()));
        offset += g.numel();
      }
    }
    GradientStats& stats = m.gradient_stats;
    ++stats.calls;
    stats.bytes = total;
    stats.buckets = static_cast<int>(buckets.size());
    stats.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  });
}

util::Status ProcessGroup::AllReduceSum(at::Tensor& values, const std::string& phase) {
  Impl& m = *impl_;
  return m.Run(phase, [&] {
    std::vector<at::Tensor> t{values};
    m.group->allreduce(t)->wait();
  });
}

util::Result<std::string> ProcessGroup::ShareFromRoot(const util::Result<std::string>& root_value,
                                                      const std::string& phase) {
  Impl& m = *impl_;
  const std::string key = "posevote/share/" + std::to_string(m.sequence++);
  std::string payload;
  try {
    if (m.options.rank == 0) {
      // "1" + bytes, or "0" + the error's code and message.
      const std::string bytes =
          root_value.ok() ? "1" + root_value.value()
                          : "0" + std::to_string(static_cast<int>(root_value.status().code())) + ":" +
                                root_value.status().message();
      m.store->set(key, std::vector<std::uint8_t>(bytes.begin(), bytes.end()));
      // Until every rank has it: the store lives in this process, which may end right after.
      for (int r = 1; r < m.options.world_size; ++r) {
        if (util::Status st = m.WaitFor(key + "/ack/" + std::to_string(r), r, phase); !st.ok()) return st;
      }
      if (!root_value.ok()) return root_value.status();
      return root_value.value();
    }
    // Without a bound while rank 0 lives: it may be validating for longer than --dist-timeout.
    if (util::Status st = m.WaitFor(key, 0, phase); !st.ok()) return st;
    const std::vector<std::uint8_t> got = m.store->get(key);
    payload.assign(got.begin(), got.end());
    m.store->set(key + "/ack/" + std::to_string(m.options.rank), std::vector<std::uint8_t>{1});
  } catch (const std::exception& e) {
    std::string what = e.what();
    if (const std::size_t nl = what.find("\nException raised from"); nl != std::string::npos) what.resize(nl);
    return util::FailedPrecondition(m.Where(phase) + ": rank 0 is gone (its process died; the store at " +
                                    m.options.host + ":" + std::to_string(m.options.port) + " closed) [c10d: " +
                                    what + "]");
  }
  if (payload.empty()) return util::Internal(m.Where(phase) + ": empty message from rank 0");
  if (payload[0] == '1') return payload.substr(1);
  const std::size_t colon = payload.find(':');
  const int code = std::atoi(payload.substr(1, colon).c_str());
  return util::Status(static_cast<util::StatusCode>(code), "rank 0: " + payload.substr(colon + 1));
}

util::Result<std::vector<std::string>> ProcessGroup::GatherToRoot(const std::string& mine, const std::string& phase) {
  Impl& m = *impl_;
  const std::string prefix = "posevote/gather/" + std::to_string(m.sequence++) + "/";
  std::vector<std::string> all;
  try {
    if (m.options.rank != 0) {
      m.store->set(prefix + std::to_string(m.options.rank), std::vector<std::uint8_t>(mine.begin(), mine.end()));
      return all;
    }
    all.push_back(mine);
    for (int r = 1; r < m.options.world_size; ++r) {
      const std::string key = prefix + std::to_string(r);
      // Without a bound while rank r lives: its shard may take longer than this one.
      if (util::Status st = m.WaitFor(key, r, phase); !st.ok()) return st;
      const std::vector<std::uint8_t> got = m.store->get(key);
      all.emplace_back(got.begin(), got.end());
      m.store->deleteKey(key);
    }
  } catch (const std::exception& e) {
    return m.Failed(phase, e);
  }
  return all;
}

util::Status ProcessGroup::Barrier(const std::string& phase) {
  Impl& m = *impl_;
  return m.Run(phase, [&] {
    c10d::BarrierOptions bo;
    bo.timeout = m.options.timeout;
    // Gloo's monitored barrier names the ranks that did not arrive.
    m.group->monitoredBarrier(bo, /*waitAllRanks=*/true);
  });
}

}  // namespace posevote::nn
