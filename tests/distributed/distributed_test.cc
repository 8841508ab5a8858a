// Process groups and data-parallel training (nn/distributed.h, nn/trainer.h; issue 19): the
// launch configuration from flags and the torchrun environment, the sampler against torch's own
// DistributedSampler (run by Debian's PyTorch), and real two-process runs over Gloo on 127.0.0.1:
// the binary spawns itself as the ranks (DistributedWorker.Run, selected by PV_DIST_ROLE).
//
// Parity test network: per-point 1×1 convolutions, without BatchNorm, or with one synchronised
// over the ranks (train.sync_batchnorm, nn/sync_batch_norm.h). In train mode an unsynchronised
// BatchNorm normalises with the statistics of the rank's batch of b, not of the global batch of
// N·b, so two ranks of b then differ from one process of 2b (checked too: the synchronised
// equality is not a tolerance that any run passes). Dropout masks are drawn per (step, rank) and
// would differ too; augmentation and sampling are seeded per sample position, so they are the same.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "posevote/nn/distributed.h"
#include "posevote/nn/input.h"
#include "posevote/nn/sync_batch_norm.h"
#include "posevote/nn/trainer.h"
#include "../train/small_world.h"

extern char** environ;

namespace posevote::nn {
namespace {

namespace fs = std::filesystem;
using std::chrono::steady_clock;

// ---- launch configuration --------------------------------------------------------------------

std::function<const char*(const char*)> Env(std::map<std::string, std::string> vars) {
  auto held = std::make_shared<std::map<std::string, std::string>>(std::move(vars));
  return [held](const char* name) -> const char* {
    auto it = held->find(name);
    return it == held->end() ? nullptr : it->second.c_str();
  };
}

TEST(ResolveDistributedTest, AloneWithoutFlagsOrEnvironment) {
  auto r = ResolveDistributed({}, Env({}));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r.value().has_value());
  // A world of one (torchrun --nproc-per-node 1) runs alone too.
  auto one = ResolveDistributed({}, Env({{"WORLD_SIZE", "1"}, {"RANK", "0"}, {"MASTER_ADDR", "h"}, {"MASTER_PORT", "1"}}));
  ASSERT_TRUE(one.ok()) << one.status().ToString();
  EXPECT_FALSE(one.value().has_value());
}

TEST(ResolveDistributedTest, TorchrunEnvironment) {
  auto r = ResolveDistributed({}, Env({{"WORLD_SIZE", "4"}, {"RANK", "3"}, {"LOCAL_RANK", "1"},
                                       {"MASTER_ADDR", "10.0.0.7"}, {"MASTER_PORT", "29500"}}));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_TRUE(r.value().has_value());
  const DistributedOptions& o = *r.value();
  EXPECT_EQ(o.host, "10.0.0.7");
  EXPECT_EQ(o.port, 29500);
  EXPECT_EQ(o.world_size, 4);
  EXPECT_EQ(o.rank, 3);
  EXPECT_EQ(o.local_rank, 1);
  EXPECT_EQ(o.backend, "gloo");
  EXPECT_EQ(o.timeout, std::chrono::milliseconds(300000));
}

TEST(ResolveDistributedTest, UrlAndFlagsWin) {
  DistributedFlags f;
  f.url = "tcp://[::1]:1234";
  f.world_size = 2;
  f.rank = 1;
  f.timeout_s = 2.5;
  auto r = ResolveDistributed(f, Env({{"WORLD_SIZE", "8"}, {"RANK", "5"}}));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_TRUE(r.value().has_value());
  EXPECT_EQ(r.value()->host, "::1");
  EXPECT_EQ(r.value()->port, 1234);
  EXPECT_EQ(r.value()->world_size, 2);
  EXPECT_EQ(r.value()->rank, 1);
  EXPECT_EQ(r.value()->timeout, std::chrono::milliseconds(2500));
}

TEST(ResolveDistributedTest, ErrorsNameTheFlagOrVariable) {
  const auto message = [](const DistributedFlags& f, std::map<std::string, std::string> env) {
    auto r = ResolveDistributed(f, Env(std::move(env)));
    EXPECT_FALSE(r.ok());
    if (r.ok()) return std::string();
    EXPECT_EQ(r.status().code(), util::StatusCode::kInvalidArgument);
    return r.status().message();
  };
  DistributedFlags url;
  url.url = "http://h:1";
  EXPECT_NE(message(url, {}).find("--dist-url"), std::string::npos);
  url.url = "tcp://host";
  EXPECT_NE(message(url, {}).find("no port"), std::string::npos);
  url.url = "tcp://host:70000";
  url.world_size = 2;
  url.rank = 0;
  EXPECT_NE(message(url, {}).find("port"), std::string::npos);
  DistributedFlags rank;
  rank.url = "tcp://h:5";
  rank.world_size = 2;
  rank.rank = 2;
  EXPECT_NE(message(rank, {}).find("rank 2 is outside 0..1"), std::string::npos);
  DistributedFlags no_rank;
  no_rank.url = "tcp://h:5";
  no_rank.world_size = 2;
  EXPECT_NE(message(no_rank, {}).find("--rank (or RANK)"), std::string::npos);
  EXPECT_NE(message({}, {{"WORLD_SIZE", "2"}, {"RANK", "0"}, {"MASTER_ADDR", "h"}}).find("MASTER_PORT"),
            std::string::npos);
  EXPECT_NE(message({}, {{"WORLD_SIZE", "two"}, {"MASTER_ADDR", "h"}, {"MASTER_PORT", "5"}}).find("WORLD_SIZE"),
            std::string::npos);
  DistributedFlags nccl;
  nccl.backend = "nccl";
  EXPECT_NE(message(nccl, {}).find("no CUDA"), std::string::npos);
  DistributedFlags bad_timeout;
  bad_timeout.timeout_s = 0;
  EXPECT_NE(message(bad_timeout, {}).find("--dist-timeout"), std::string::npos);
}

// ---- the sampler against torch's DistributedSampler ------------------------------------------

std::string RunCommand(const std::string& command) {
  std::string out;
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return out;
  char buf[4096];
  while (std::fgets(buf, sizeof(buf), pipe) != nullptr) out += buf;
  pclose(pipe);
  return out;
}

TEST(ShardPositionsTest, EqualsTorchDistributedSampler) {
  // torch's sampler over range(n) without shuffling yields the padded positions' elements p % n.
  const std::vector<std::tuple<int, int>> cases = {{8, 2}, {7, 2}, {5, 3}, {2, 4}, {1, 3}, {10, 4}, {6, 1}};
  std::string script = "from torch.utils.data import DistributedSampler\n";
  for (const auto& [n, w] : cases) {
    for (int r = 0; r < w; ++r) {
      script += "print(' '.join(str(i) for i in DistributedSampler(range(" + std::to_string(n) + "), num_replicas=" +
                std::to_string(w) + ", rank=" + std::to_string(r) + ", shuffle=False)))\n";
    }
  }
  const fs::path py = fs::temp_directory_path() / ("posevote_sampler_" + std::to_string(::getpid()) + ".py");
  {
    std::FILE* f = std::fopen(py.c_str(), "w");
    ASSERT_NE(f, nullptr);
    std::fputs(script.c_str(), f);
    std::fclose(f);
  }
  const std::string torch_out = RunCommand("PYTHONDONTWRITEBYTECODE=1 /usr/bin/python3 " + py.string());
  fs::remove(py);
  std::string ours;
  for (const auto& [n, w] : cases) {
    for (int r = 0; r < w; ++r) {
      std::string line;
      for (std::size_t p : ShardPositions(static_cast<std::size_t>(n), w, r)) {
        line += (line.empty() ? "" : " ") + std::to_string(p % static_cast<std::size_t>(n));
      }
      ours += line + "\n";
    }
  }
  EXPECT_EQ(ours, torch_out);
}

TEST(ShardPositionsTest, DisjointShardsCoverThePaddedOrder) {
  std::vector<int> seen(12, 0);
  for (int r = 0; r < 4; ++r) {
    for (std::size_t p : ShardPositions(10, 4, r)) ++seen.at(p);
  }
  for (int c : seen) EXPECT_EQ(c, 1);
}

// ---- BatchNorm layers that can synchronise ---------------------------------------------------

TEST(SyncBatchNormTest, PlainBatchNormLayersAreFoundByPath) {
  auto root = std::make_shared<torch::nn::Module>();
  auto inner = root->register_module("inner", std::make_shared<torch::nn::Module>());
  inner->register_module("plain", torch::nn::BatchNorm2d(4));
  root->register_module("synced", SyncBatchNorm1d(4));
  root->register_module("seq", torch::nn::Sequential(torch::nn::Linear(2, 2), SyncBatchNorm2d(2)));
  const BatchNormLayers found = FindBatchNormLayers(*root);
  EXPECT_EQ(found.synchronisable, 2);
  EXPECT_EQ(found.plain, (std::vector<std::string>{"inner.plain"}));
  // Without a sync attached it is torch's BatchNorm, bit for bit, in training and in eval mode.
  torch::manual_seed(3);
  SyncBatchNorm2d ours(3);
  torch::nn::BatchNorm2d theirs(3);
  const at::Tensor x = torch::randn({2, 3, 4, 5}) * 3 + 1;
  EXPECT_TRUE(torch::equal(ours->forward(x), theirs->forward(x)));
  EXPECT_TRUE(torch::equal(ours->running_var, theirs->running_var));
  ours->eval(), theirs->eval();
  EXPECT_TRUE(torch::equal(ours->forward(x), theirs->forward(x)));
}

// ---- spawning ranks ----------------------------------------------------------------------------

// This test binary as a worker, with PV_DIST_* set to `vars`.
pid_t SpawnWorker(const std::map<std::string, std::string>& vars) {
  std::vector<std::string> env_strings;
  for (char** e = environ; *e != nullptr; ++e) env_strings.emplace_back(*e);
  for (const auto& [k, v] : vars) env_strings.push_back(k + "=" + v);
  std::vector<char*> envp;
  for (std::string& s : env_strings) envp.push_back(s.data());
  envp.push_back(nullptr);
  std::string exe = fs::read_symlink("/proc/self/exe").string(), filter = "--gtest_filter=DistributedWorker.Run",
              brief = "--gtest_brief=1";
  char* argv[] = {exe.data(), filter.data(), brief.data(), nullptr};
  pid_t pid = -1;
  if (posix_spawn(&pid, exe.c_str(), nullptr, nullptr, argv, envp.data()) != 0) return -1;
  return pid;
}

// The exit status of `pid` (-1 if it had to be killed at the deadline).
int WaitFor(pid_t pid, steady_clock::time_point deadline) {
  while (true) {
    int status = 0;
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    if (steady_clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

DistributedOptions Loopback(int port, int world, int rank, double timeout_s) {
  DistributedOptions o;
  o.host = "127.0.0.1";
  o.port = port;
  o.world_size = world;
  o.rank = rank;
  o.local_rank = rank;
  o.timeout = std::chrono::milliseconds(static_cast<std::int64_t>(timeout_s * 1000));
  return o;
}

// ---- the training world ------------------------------------------------------------------------

// PointMlp, without BatchNorm unless `batch_norm` (see the top of the file).
TrainableModel PerPointNetwork(std::uint64_t seed, bool batch_norm = false) {
  torch::manual_seed(seed);
  PointMlp net(3, 9, batch_norm);
  return Trainable(net, [net](const NetworkInput& in) mutable { return net->forward(in); }, 3);
}

pipeline::TrainOptions Options(int batch_size, bool sync_batchnorm) {
  pipeline::TrainOptions o;
  o.sync_batchnorm = sync_batchnorm;
  o.epochs = 2;
  o.batch_size = batch_size;
  o.base_lr = 1e-3, o.max_lr = 1e-2;
  o.lr_cycles = 1;
  o.clip_grad_norm = 10;
  o.seed = 5;
  o.loader_threads = 1;
  o.prefetch = 2;
  return o;
}

constexpr int kFrames = 8, kRankBatch = 2;

// Trains; `stop_after` > 0 stops after that epoch. The parameters, then the buffers (BatchNorm's
// running statistics; detached copies), or the error.
util::Result<std::vector<at::Tensor>> Train(const TrainableModel& model, int batch_size, const fs::path& dir,
                                            ProcessGroup* group, bool resume, int stop_after,
                                            bool sync_batchnorm = false) {
  static const TrainingSet set = SmallSet(kFrames, 300);
  auto trainer = Trainer::Create(model, Options(batch_size, sync_batchnorm), SmallPreprocess(), set, dir, group);
  if (!trainer.ok()) return trainer.status();
  TrainerCallbacks cb;
  int epochs = 0;
  cb.on_epoch = [&](const EpochRecord&) { ++epochs; };
  cb.stop_requested = [&] { return stop_after > 0 && epochs >= stop_after; };
  auto summary = trainer.value()->Run(resume, cb);
  if (!summary.ok()) return summary.status();
  std::vector<at::Tensor> params;
  for (const at::Tensor& p : model.module->parameters()) params.push_back(p.detach().clone());
  for (const at::Tensor& b : model.module->buffers()) params.push_back(b.detach().clone());
  return params;
}

void SaveTensors(const std::vector<at::Tensor>& tensors, const fs::path& path) {
  torch::serialize::OutputArchive archive;
  for (std::size_t i = 0; i < tensors.size(); ++i) archive.write(std::to_string(i), tensors[i]);
  archive.save_to(path.string());
}

std::vector<at::Tensor> LoadTensors(const fs::path& path, std::size_t count) {
  torch::serialize::InputArchive archive;
  archive.load_from(path.string());
  std::vector<at::Tensor> out(count);
  for (std::size_t i = 0; i < count; ++i) archive.read(std::to_string(i), out[i]);
  return out;
}

// Largest |a − b| / max |b| over the tensors.
double RelativeDifference(const std::vector<at::Tensor>& a, const std::vector<at::Tensor>& b) {
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const at::Tensor x = a[i].to(torch::kFloat64), y = b[i].to(torch::kFloat64);
    const double scale = std::max(1e-12, y.abs().max().item<double>());
    worst = std::max(worst, (x - y).abs().max().item<double>() / scale);
  }
  return worst;
}

std::string Var(const char* name) {
  const char* v = std::getenv(name);
  return v == nullptr ? "" : v;
}

// The worker side of the multi-process tests; skipped unless spawned.
TEST(DistributedWorker, Run) {
  const std::string role = Var("PV_DIST_ROLE");
  if (role.empty()) GTEST_SKIP() << "spawned by the multi-process tests only";
  const int rank = std::atoi(Var("PV_DIST_RANK").c_str()), world = std::atoi(Var("PV_DIST_WORLD").c_str());
  auto group = ProcessGroup::Create(Loopback(std::atoi(Var("PV_DIST_PORT").c_str()), world, rank,
                                             std::atof(Var("PV_DIST_TIMEOUT").c_str())));
  ASSERT_TRUE(group.ok()) << group.status().ToString();
  if (role == "train" || role == "train-bn" || role == "train-syncbn") {
    const fs::path dir = Var("PV_DIST_DIR");
    auto params = Train(PerPointNetwork(100 + rank, role != "train"),  // different initialisations: the broadcast must win
                        kRankBatch, dir / "run", group.value().get(), false, std::atoi(Var("PV_DIST_STOP").c_str()),
                        role == "train-syncbn");
    ASSERT_TRUE(params.ok()) << params.status().ToString();
    SaveTensors(params.value(), dir / ("rank" + std::to_string(rank) + ".pt"));
  } else if (role == "die") {
    // One collective, then this rank is killed outright.
    at::Tensor x = torch::ones({4}, torch::kFloat64);
    ASSERT_TRUE(group.value()->AllReduceSum(x, "first").ok());
    ::raise(SIGKILL);
  } else if (role == "survive") {
    // One collective, then a second one that fails (another rank was killed): the error to a file.
    at::Tensor x = torch::ones({4}, torch::kFloat64);
    ASSERT_TRUE(group.value()->AllReduceSum(x, "first").ok());
    const util::Status st = group.value()->AllReduceSum(x, "epoch 1 step 2: all-reduce of the gradients");
    std::FILE* f = std::fopen((fs::path(Var("PV_DIST_DIR")) / "error.txt").c_str(), "w");
    std::fputs(st.ok() ? "ok" : st.message().c_str(), f);
    std::fclose(f);
    std::exit(3);
  } else if (role == "train-die") {
    // Trains; rank 1 is killed during epoch 2 (by on_step: only rank 0 calls it, so via the loss).
    auto model = PerPointNetwork(7);
    const auto forward = model.forward;
    int calls = 0;
    model.forward = [forward, &calls, rank](const NetworkInput& in) {
      if (rank == 1 && ++calls == 3) ::raise(SIGKILL);
      return forward(in);
    };
    auto params = Train(model, kRankBatch, fs::path(Var("PV_DIST_DIR")) / "run", group.value().get(), false, 0);
    ASSERT_FALSE(params.ok());
    std::FILE* f = std::fopen((fs::path(Var("PV_DIST_DIR")) / "error.txt").c_str(), "w");
    std::fputs(params.status().message().c_str(), f);
    std::fclose(f);
    std::exit(3);
  }
}

// ---- two ranks against one process -------------------------------------------------------------

class TwoRanks : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("posevote_distributed_test_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  // Both ranks as workers; their exit codes.
  std::vector<int> RunWorkers(const std::string& role, double timeout_s, int stop_after = 0) {
    const int port = nn::FreeLoopbackPort();
    std::vector<pid_t> pids;
    for (int r = 0; r < 2; ++r) {
      pids.push_back(SpawnWorker({{"PV_DIST_ROLE", role}, {"PV_DIST_RANK", std::to_string(r)}, {"PV_DIST_WORLD", "2"},
                                  {"PV_DIST_PORT", std::to_string(port)}, {"PV_DIST_TIMEOUT", std::to_string(timeout_s)},
                                  {"PV_DIST_DIR", dir_.string()}, {"PV_DIST_STOP", std::to_string(stop_after)},
                                  {"POSEVOTE_THREADS", "1"}, {"OMP_NUM_THREADS", "1"}}));
    }
    const auto deadline = steady_clock::now() + std::chrono::seconds(90);
    std::vector<int> codes;
    for (pid_t pid : pids) codes.push_back(pid > 0 ? WaitFor(pid, deadline) : -2);
    return codes;
  }
  fs::path dir_;
};

// Two processes with batch b each = one process with batch 2b on the same frames in the same
// order: 2 epochs of 8 frames, 2 steps each, augmentation on.
TEST_F(TwoRanks, DataParallelEqualsOneProcessWithTheGlobalBatch) {
  const std::vector<int> codes = RunWorkers("train", 30);
  ASSERT_EQ(codes, (std::vector<int>{0, 0}));
  const TrainableModel single_model = PerPointNetwork(100);
  auto single = Train(single_model, 2 * kRankBatch, dir_ / "single", nullptr, false, 0);
  ASSERT_TRUE(single.ok()) << single.status().ToString();
  const auto rank0 = LoadTensors(dir_ / "rank0.pt", single.value().size());
  const auto rank1 = LoadTensors(dir_ / "rank1.pt", single.value().size());
  EXPECT_EQ(RelativeDifference(rank0, rank1), 0.0);  // the same averaged gradients on both
  const double difference = RelativeDifference(rank0, single.value());
  EXPECT_LT(difference, 1e-6);
  RecordProperty("max_relative_difference", std::to_string(difference));
  std::printf("two ranks of batch %d vs one process of batch %d: max relative parameter difference %.3g\n", kRankBatch,
              2 * kRankBatch, difference);
  // Training moved the weights (the comparison is not between two initialisations).
  EXPECT_GT(RelativeDifference(PerPointNetwork(100).module->parameters(), single.value()), 1e-3);
  // Only rank 0 wrote the run; its state records the world size.
  EXPECT_TRUE(fs::exists(dir_ / "run" / "checkpoints" / "epoch_0002.pt"));
  std::ifstream state(dir_ / "run" / "trainer_state.json");
  std::string text((std::istreambuf_iterator<char>(state)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("\"world_size\": 2"), std::string::npos) << text;
  // steps.csv holds the global batch's losses: equal to the single process's.
  std::ifstream a(dir_ / "run" / "steps.csv"), b(dir_ / "single" / "steps.csv");
  std::string la, lb;
  int rows = 0;
  while (std::getline(a, la) && std::getline(b, lb)) {
    if (rows++ == 0) continue;
    std::vector<double> va, vb;
    std::stringstream sa(la), sb(lb);
    for (std::string c; std::getline(sa, c, ',');) va.push_back(std::stod(c));
    for (std::string c; std::getline(sb, c, ',');) vb.push_back(std::stod(c));
    for (int col = 1; col <= 6; ++col) EXPECT_NEAR(va[col], vb[col], 1e-5 * std::abs(vb[col]) + 1e-7) << la << " | " << lb;
  }
  EXPECT_EQ(rows, 5);
}

// train.sync_batchnorm on a network with BatchNorm: two processes with batch b each = one
// process with batch 2b (parameters and running statistics), as for the network without
// BatchNorm above; without the sync they differ (each rank normalises with its own batch).
TEST_F(TwoRanks, SyncBatchNormEqualsOneProcessWithTheGlobalBatch) {
  ASSERT_EQ(RunWorkers("train-syncbn", 30), (std::vector<int>{0, 0}));
  auto single = Train(PerPointNetwork(100, true), 2 * kRankBatch, dir_ / "single", nullptr, false, 0, true);
  ASSERT_TRUE(single.ok()) << single.status().ToString();
  ASSERT_EQ(single.value().size(), 5u + 3u);  // c1's weight, bn's and c2's weights and biases; bn's 3 buffers
  const auto rank0 = LoadTensors(dir_ / "rank0.pt", single.value().size());
  const auto rank1 = LoadTensors(dir_ / "rank1.pt", single.value().size());
  EXPECT_EQ(RelativeDifference(rank0, rank1), 0.0);
  const double synced = RelativeDifference(rank0, single.value());
  EXPECT_LT(synced, 1e-6);
  EXPECT_GT(RelativeDifference(PerPointNetwork(100, true).module->parameters(),
                               {single.value().begin(), single.value().begin() + 5}),
            1e-3);
  // The same run without the sync.
  fs::remove_all(dir_ / "run");
  ASSERT_EQ(RunWorkers("train-bn", 30), (std::vector<int>{0, 0}));
  const double per_rank = RelativeDifference(LoadTensors(dir_ / "rank0.pt", single.value().size()), single.value());
  EXPECT_GT(per_rank, 1e-4);
  std::printf("BatchNorm, two ranks of batch %d vs one process of batch %d: max relative difference %.3g with "
              "train.sync_batchnorm, %.3g without\n",
              kRankBatch, 2 * kRankBatch, synced, per_rank);
}

// A run of two ranks stopped after epoch 1, resumed by one process with the global batch: the
// same weights as one process's uninterrupted run.
TEST_F(TwoRanks, ResumeWithAnotherWorldSize) {
  const std::vector<int> codes = RunWorkers("train", 30, /*stop_after=*/1);
  ASSERT_EQ(codes, (std::vector<int>{0, 0}));
  ASSERT_TRUE(fs::exists(dir_ / "run" / "checkpoints" / "epoch_0001.pt"));
  ASSERT_FALSE(fs::exists(dir_ / "run" / "checkpoints" / "epoch_0002.pt"));
  auto resumed = Train(PerPointNetwork(1), 2 * kRankBatch, dir_ / "run", nullptr, true, 0);
  ASSERT_TRUE(resumed.ok()) << resumed.status().ToString();
  auto straight = Train(PerPointNetwork(100), 2 * kRankBatch, dir_ / "single", nullptr, false, 0);
  ASSERT_TRUE(straight.ok()) << straight.status().ToString();
  EXPECT_LT(RelativeDifference(resumed.value(), straight.value()), 1e-6);
}

// ---- faults ------------------------------------------------------------------------------------

TEST(FaultsTest, PortInUseIsAClearError) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_ANY);
  addr.sin_port = 0;
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  ASSERT_EQ(::listen(fd, 1), 0);
  socklen_t len = sizeof(addr);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  auto group = ProcessGroup::Create(Loopback(ntohs(addr.sin_port), 2, 0, 2));
  ::close(fd);
  ASSERT_FALSE(group.ok());
  EXPECT_NE(group.status().message().find("already in use"), std::string::npos) << group.status().message();
  EXPECT_NE(group.status().message().find("rank 0 of 2: rendezvous"), std::string::npos) << group.status().message();
}

TEST(FaultsTest, ARankThatNeverArrivesIsNamed) {
  const auto start = steady_clock::now();
  auto group = ProcessGroup::Create(Loopback(nn::FreeLoopbackPort(), 3, 0, 1.5));
  const double seconds = std::chrono::duration<double>(steady_clock::now() - start).count();
  ASSERT_FALSE(group.ok());
  EXPECT_NE(group.status().message().find("ranks 1, 2 never arrived"), std::string::npos) << group.status().message();
  EXPECT_LT(seconds, 30.0);  // bounded by the timeout, not a hang (generous for a loaded machine)
}

// A rank started before rank 0 retries for (about) the timeout: torchrun starts them in any
// order. (c10d's connect loop works in whole seconds and gives up a second early: a timeout
// under 2 s does not retry at all.)
TEST(FaultsTest, RankZeroThatNeverAnswersIsNamed) {
  const auto start = steady_clock::now();
  auto group = ProcessGroup::Create(Loopback(nn::FreeLoopbackPort(), 2, 1, 3));
  const double seconds = std::chrono::duration<double>(steady_clock::now() - start).count();
  ASSERT_FALSE(group.ok());
  EXPECT_GT(seconds, 1.0) << group.status().message();
  EXPECT_LT(seconds, 30.0);
  EXPECT_NE(group.status().message().find("rank 1 of 2: rendezvous: rank 0 (the store at 127.0.0.1:"),
            std::string::npos)
      << group.status().message();
}

// This process as rank 0 of `world` (the others spawned on `port`, `victim` among them with the
// "die" role): one collective with all of them, then, once the victim is killed, the next
// collective's status (checked to come within the bound).
util::Status CollectiveAfterAKill(int port, int world, pid_t victim) {
  auto group = ProcessGroup::Create(Loopback(port, world, 0, 20));
  EXPECT_TRUE(group.ok()) << group.status().ToString();
  if (!group.ok()) return group.status();
  at::Tensor x = torch::ones({4}, torch::kFloat64);
  EXPECT_TRUE(group.value()->AllReduceSum(x, "first").ok());
  EXPECT_EQ(x[0].item<double>(), static_cast<double>(world));
  EXPECT_EQ(WaitFor(victim, steady_clock::now() + std::chrono::seconds(30)), 128 + SIGKILL);
  const auto start = steady_clock::now();
  const util::Status st = group.value()->AllReduceSum(x, "epoch 1 step 2: all-reduce of the gradients");
  EXPECT_LT(std::chrono::duration<double>(steady_clock::now() - start).count(), 25.0);
  return st;
}

// A rank killed between collectives: the survivor's next collective fails with the rank and phase.
TEST(FaultsTest, AKilledRankEndsTheOtherWithAnError) {
  const int port = nn::FreeLoopbackPort();
  const pid_t child = SpawnWorker({{"PV_DIST_ROLE", "die"}, {"PV_DIST_RANK", "1"}, {"PV_DIST_WORLD", "2"},
                                   {"PV_DIST_PORT", std::to_string(port)}, {"PV_DIST_TIMEOUT", "20"}});
  ASSERT_GT(child, 0);
  const util::Status st = CollectiveAfterAKill(port, 2, child);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("rank 0 of 2: epoch 1 step 2: all-reduce of the gradients: rank 1"), std::string::npos)
      << st.message();
}

// Three ranks, rank 2 killed between collectives: both others name it (their heartbeats go on,
// its stopped) with the phase.
TEST(FaultsTest, AKilledRankAmongThreeIsNamedByTheOthers) {
  const fs::path dir = fs::temp_directory_path() / ("posevote_distributed_test_three_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const int port = nn::FreeLoopbackPort();
  const auto worker = [&](const char* role, int rank) {
    return SpawnWorker({{"PV_DIST_ROLE", role}, {"PV_DIST_RANK", std::to_string(rank)}, {"PV_DIST_WORLD", "3"},
                        {"PV_DIST_PORT", std::to_string(port)}, {"PV_DIST_TIMEOUT", "20"},
                        {"PV_DIST_DIR", dir.string()}});
  };
  const pid_t survivor = worker("survive", 1), victim = worker("die", 2);
  ASSERT_GT(survivor, 0);
  ASSERT_GT(victim, 0);
  const util::Status st = CollectiveAfterAKill(port, 3, victim);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("rank 0 of 3: epoch 1 step 2: all-reduce of the gradients: rank 2 is gone"),
            std::string::npos)
      << st.message();
  EXPECT_EQ(WaitFor(survivor, steady_clock::now() + std::chrono::seconds(30)), 3);
  std::ifstream is(dir / "error.txt");
  const std::string error((std::istreambuf_iterator<char>(is)), std::istreambuf_iterator<char>());
  EXPECT_NE(error.find("rank 1 of 3: epoch 1 step 2: all-reduce of the gradients: rank 2 is gone"), std::string::npos)
      << error;
  fs::remove_all(dir);
}

// A training rank killed mid-epoch: the other stops with an error within the timeout.
TEST_F(TwoRanks, AKilledTrainingRankStopsTheOther) {
  const auto start = steady_clock::now();
  const std::vector<int> codes = RunWorkers("train-die", 10);
  EXPECT_LT(std::chrono::duration<double>(steady_clock::now() - start).count(), 60.0);
  EXPECT_EQ(codes[0], 3);              // rank 0 returned the error
  EXPECT_EQ(codes[1], 128 + SIGKILL);  // rank 1 was killed in its first step of epoch 2
  std::ifstream is(dir_ / "error.txt");
  const std::string error((std::istreambuf_iterator<char>(is)), std::istreambuf_iterator<char>());
  EXPECT_NE(error.find("rank 0 of 2: epoch 2 step 3: all-reduce of the losses: rank 1 is gone"), std::string::npos)
      << error;
  // The checkpoint written before the fault is there to resume from.
  EXPECT_TRUE(fs::exists(dir_ / "run" / "checkpoints" / "epoch_0001.pt"));
}

}  // namespace
}  // namespace posevote::nn
