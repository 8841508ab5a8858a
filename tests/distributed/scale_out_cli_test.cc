// Sharded evaluation and the process-group flags on the real command line (docs/scale-out.md):
// `eval --shard I/N` + `eval --merge`, and (torch builds) two `eval --dist-url` ranks on
// 127.0.0.1, each against the one-process run of the same split: the CSVs row for row (all but
// the wall-time column) and every score of eval.json.
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <future>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "../apps/cli_run.h"
#include "posevote/io/results.h"
#include "posevote/nn/distributed.h"

namespace {

namespace fs = std::filesystem;
namespace io = posevote::io;

using posevote::testing::CliRun;
using posevote::testing::Contains;
using posevote::testing::Posevote;

const fs::path& Root() {
  static const fs::path dir = fs::temp_directory_path() / ("posevote_scale_out_cli_" + std::to_string(::getpid()));
  return dir;
}

// Three scenes of two frames (written once per test binary).
const fs::path& Dataset() {
  static const fs::path out = [] {
    const fs::path dir = Root() / "data";
    fs::remove_all(dir);
    const CliRun r = Posevote("synth --out " + dir.string() + " --scenes 3 --frames 2 --seed 21 --width 160 --height 120");
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return dir;
  }();
  return out;
}

std::string EvalArgs(const fs::path& out) {
  return "eval --config " + std::string(POSEVOTE_SOURCE_DIR) + "/configs/oracle.yaml --dataset " + Dataset().string() +
         " --compare-voter voter/meanshift --no-vsd --out " + out.string();
}

// The one-process run (once per test binary).
const fs::path& Single() {
  static const fs::path out = [] {
    const fs::path dir = Root() / "single";
    const CliRun r = Posevote(EvalArgs(dir));
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return dir;
  }();
  return out;
}

const char* kCsv = "posevote-oracle_data-test.csv";
const char* kMeanShiftCsv = "posevote-oracle-meanshift_data-test.csv";

// The rows of a results CSV without the wall-time column, in file order.
std::vector<std::string> RowsWithoutTime(const fs::path& csv) {
  auto results = io::ReadBopResults(csv);
  EXPECT_TRUE(results.ok()) << results.status().message();
  std::vector<std::string> rows;
  if (!results.ok()) return rows;
  for (io::BopResult& r : results.value()) r.time_s = -1;
  auto text = io::FormatBopResults(results.value());
  EXPECT_TRUE(text.ok());
  std::string line;
  std::istringstream is(text.value());
  while (std::getline(is, line)) rows.push_back(line);
  return rows;
}

nlohmann::json Scores(const fs::path& json_path) {
  std::ifstream is(json_path);
  nlohmann::json j = nlohmann::json::parse(is);
  nlohmann::json s = {{"totals", j["totals"]}, {"objects", j["objects"]}, {"counts", j["counts"]},
                      {"instances", j["instances"]}, {"frames", j["run"]["frames"]},
                      {"refused_frames", j["run"]["refused_frames"]}};
  for (const auto& c : j["compare"]) s["compare"].push_back({{"totals", c["totals"]}, {"objects", c["objects"]}});
  return s;
}

void ExpectSameAsSingle(const fs::path& out) {
  for (const char* csv : {kCsv, kMeanShiftCsv}) {
    const auto single = RowsWithoutTime(Single() / csv), other = RowsWithoutTime(out / csv);
    EXPECT_GT(single.size(), 6u) << csv;
    EXPECT_EQ(single, other) << csv;
  }
  EXPECT_EQ(Scores(Single() / "eval.json"), Scores(out / "eval.json"));
}

TEST(ScaleOutCli, ShardsMergedEqualOneProcess) {
  const fs::path s0 = Root() / "shard0", s1 = Root() / "shard1", merged = Root() / "merged";
  const CliRun a = Posevote(EvalArgs(s0) + " --shard 0/2");
  ASSERT_EQ(a.exit_code, 0) << a.output;
  const CliRun b = Posevote(EvalArgs(s1) + " --shard 1/2");
  ASSERT_EQ(b.exit_code, 0) << b.output;
  // Whole scenes, balanced: 6 frames in scenes of 2 cut at frame 2 (the boundary nearest 3).
  EXPECT_TRUE(Contains(a.output, "shard 0/2: frames [0, 2) of 6")) << a.output;
  EXPECT_TRUE(Contains(b.output, "shard 1/2: frames [2, 6) of 6")) << b.output;
  const fs::path p0 = s0 / "posevote-oracle-shard0of2_data-test.csv", p1 = s1 / "posevote-oracle-shard1of2_data-test.csv";
  ASSERT_TRUE(fs::exists(p0.string() + ".shard.json")) << a.output;
  // In any order.
  const CliRun m = Posevote("eval --merge " + p1.string() + " " + p0.string() + " --dataset " + Dataset().string() +
                            " --no-vsd --out " + merged.string());
  ASSERT_EQ(m.exit_code, 0) << m.output;
  ExpectSameAsSingle(merged);

  // A missing shard, a shard given twice, a CSV of another run: clear errors, exit 1.
  const CliRun missing = Posevote("eval --merge " + p0.string() + " --dataset " + Dataset().string() + " --out " +
                                  (Root() / "m2").string());
  EXPECT_EQ(missing.exit_code, 1) << missing.output;
  EXPECT_TRUE(Contains(missing.output, "error: eval --merge: shard 1 of 2 is missing")) << missing.output;
  const CliRun twice = Posevote("eval --merge " + p0.string() + " " + p0.string() + " --dataset " + Dataset().string() +
                                " --out " + (Root() / "m3").string());
  EXPECT_EQ(twice.exit_code, 1) << twice.output;
  EXPECT_TRUE(Contains(twice.output, "shard 0 is given twice")) << twice.output;
  fs::copy_file(Single() / kCsv, Root() / "other.csv", fs::copy_options::overwrite_existing);
  fs::copy_file(p1.string() + ".shard.json", Root() / "other.csv.shard.json", fs::copy_options::overwrite_existing);
  const CliRun other = Posevote("eval --merge " + p0.string() + " " + (Root() / "other.csv").string() + " --dataset " +
                                Dataset().string() + " --out " + (Root() / "m4").string());
  EXPECT_EQ(other.exit_code, 1) << other.output;
  EXPECT_TRUE(Contains(other.output, "the files are not of one run")) << other.output;
}

TEST(ScaleOutCli, ShardUsageErrors) {
  for (const std::string bad : {"2/2", "1", "a/b", "-1/3", "1/0"}) {
    const CliRun r = Posevote(EvalArgs(Root() / "bad") + " --shard " + bad);
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.output;
    EXPECT_TRUE(Contains(r.output, "--shard: expected I/N")) << r.output;
  }
  const CliRun r = Posevote("eval --merge x.csv --results y.csv --dataset " + Dataset().string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

#ifdef POSEVOTE_WITH_TORCH
// Two ranks of one process group: each runs its shard, rank 0 writes the one CSV and report.
TEST(ScaleOutCli, ProcessGroupEvalEqualsOneProcess) {
  const fs::path out = Root() / "group";
  const std::string url = " --dist-url tcp://127.0.0.1:" + std::to_string(posevote::nn::FreeLoopbackPort()) + " --world-size 2 --dist-timeout 60";
  auto rank1 = std::async(std::launch::async, [&] { return Posevote(EvalArgs(Root() / "group1") + url + " --rank 1"); });
  const CliRun rank0 = Posevote(EvalArgs(out) + url + " --rank 0");
  const CliRun r1 = rank1.get();
  ASSERT_EQ(rank0.exit_code, 0) << rank0.output;
  ASSERT_EQ(r1.exit_code, 0) << r1.output;
  EXPECT_FALSE(fs::exists(Root() / "group1" / kCsv));  // only rank 0 writes
  ExpectSameAsSingle(out);
}

TEST(ScaleOutCli, ProcessGroupFlagErrors) {
  const CliRun rank = Posevote(EvalArgs(Root() / "bad") + " --dist-url tcp://127.0.0.1:1 --world-size 2 --rank 2");
  EXPECT_EQ(rank.exit_code, 2) << rank.output;
  EXPECT_TRUE(Contains(rank.output, "rank 2 is outside 0..1")) << rank.output;
  const CliRun nccl = Posevote(EvalArgs(Root() / "bad") + " --dist-backend nccl");
  EXPECT_EQ(nccl.exit_code, 2) << nccl.output;
  EXPECT_TRUE(Contains(nccl.output, "no CUDA/NCCL")) << nccl.output;
  // torchrun's environment without MASTER_PORT.
  const CliRun env = Posevote("train --config " + std::string(POSEVOTE_SOURCE_DIR) + "/configs/dftr-tiny.yaml --dataset " +
                                  Dataset().string() + " --out " + (Root() / "t").string(),
                              "WORLD_SIZE=2 RANK=0 MASTER_ADDR=127.0.0.1");
  EXPECT_EQ(env.exit_code, 2) << env.output;
  EXPECT_TRUE(Contains(env.output, "MASTER_PORT is not set")) << env.output;
  EXPECT_FALSE(fs::exists(Root() / "t"));
}
#endif

}  // namespace
