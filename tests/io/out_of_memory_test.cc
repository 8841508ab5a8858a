// Out of memory while reading a file is a kResourceExhausted Status naming the file, never an
// abort. Each case runs in a child process (fork) whose address space is capped with
// setrlimit(RLIMIT_AS) a little above what it already uses, so that reading a large JSON file
// runs out of memory; the child reports the status it got through a pipe and exits normally.
// The scene case goes through BopDataset's lazy parse under std::call_once, where an escaping
// std::bad_alloc used to abort the process ("libgcc_s.so.1 must be installed for unwinding to
// work": glibc cannot load the unwinder for pthread_once's frames without memory).
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <functional>
#include <string>

#include "bop_fixture.h"
#include "io_test_util.h"
#include "posevote/io/bop.h"

namespace posevote::io {
namespace {

namespace fs = std::filesystem;
using testing::BopFixture;
using testing::TempDir;

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitized = true;  // the sanitizers reserve terabytes of address space up front
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif
#else
constexpr bool kSanitized = false;
#endif

// Address space this process maps now, in bytes (/proc/self/statm's first field, in pages).
std::size_t MappedBytes() {
  std::ifstream statm("/proc/self/statm");
  std::size_t pages = 0;
  statm >> pages;
  return pages * static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
}

struct ChildOutcome {
  bool exited = false;  // exited normally (not killed by a signal such as SIGABRT)
  int exit_code = -1;
  std::string report;  // what the child wrote: "CODE_NAME: message"
};

// Runs `read` in a child limited to its current address space plus `headroom` bytes.
ChildOutcome RunWithMemoryLimit(std::size_t headroom, const std::function<util::Status()>& read) {
  int fds[2];
  PV_CHECK(pipe(fds) == 0);
  std::fflush(nullptr);
  const pid_t pid = fork();
  PV_CHECK(pid >= 0);
  if (pid == 0) {
    close(fds[0]);
    const rlim_t limit = MappedBytes() + headroom;
    const rlimit cap{limit, limit};
    if (setrlimit(RLIMIT_AS, &cap) != 0) _exit(3);
    const util::Status status = read();
    const std::string text = status.ToString();
    const ssize_t written = write(fds[1], text.data(), text.size());
    _exit(written == static_cast<ssize_t>(text.size()) ? 0 : 4);
  }
  close(fds[1]);
  ChildOutcome outcome;
  char buffer[4096];
  ssize_t n = 0;
  while ((n = ::read(fds[0], buffer, sizeof(buffer))) > 0) outcome.report.append(buffer, static_cast<std::size_t>(n));
  close(fds[0]);
  int wstatus = 0;
  PV_CHECK(waitpid(pid, &wstatus, 0) == pid);
  outcome.exited = WIFEXITED(wstatus);
  outcome.exit_code = outcome.exited ? WEXITSTATUS(wstatus) : -WTERMSIG(wstatus);
  return outcome;
}

// scene_gt.json with `count` instances in image 0: about 130 bytes of text and several hundred
// bytes of parsed JSON each.
void WriteLargeSceneGt(const fs::path& path, int count) {
  std::ofstream out(path);
  out << "{\"0\": [";
  for (int i = 0; i < count; ++i) {
    out << (i == 0 ? "" : ", ")
        << "{\"cam_R_m2c\": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], \"cam_t_m2c\": [1.5, -2.5, 800.0], "
           "\"obj_id\": 1}";
  }
  out << "]}\n";
}

// Enough instances that parsing needs far more than kHeadroom, few enough that the text fits.
constexpr int kInstances = 300000;            // ≈ 40 MB of text
constexpr std::size_t kHeadroom = 160 << 20;  // 160 MiB above what the child maps at the fork

TEST(OutOfMemoryTest, ALargeSceneGtUnderAMemoryLimitIsResourceExhaustedNotAnAbort) {
  if (kSanitized) GTEST_SKIP() << "RLIMIT_AS cannot cap a sanitized process";
  const TempDir dir;
  BopFixture fixture(dir.path());
  const fs::path scene_gt = fixture.ScenePath(1) / "scene_gt.json";
  fs::remove(fixture.ScenePath(1) / "scene_gt_info.json");
  WriteLargeSceneGt(scene_gt, kInstances);
  util::Result<BopDataset> dataset = BopDataset::Open(dir.path());
  ASSERT_TRUE(dataset.ok()) << dataset.status().ToString();
  const ChildOutcome outcome = RunWithMemoryLimit(kHeadroom, [&] { return dataset->ImageIds(1).status(); });
  ASSERT_TRUE(outcome.exited) << "the child was killed by signal " << -outcome.exit_code
                              << "; it said: " << outcome.report;
  ASSERT_EQ(outcome.exit_code, 0) << outcome.report;
  EXPECT_EQ(outcome.report.rfind("resource_exhausted: ", 0), 0u) << outcome.report;
  EXPECT_NE(outcome.report.find("out of memory"), std::string::npos) << outcome.report;
  EXPECT_NE(outcome.report.find(fixture.ScenePath(1).string()), std::string::npos) << outcome.report;
}

TEST(OutOfMemoryTest, ALargeTargetsFileUnderAMemoryLimitIsResourceExhausted) {
  if (kSanitized) GTEST_SKIP() << "RLIMIT_AS cannot cap a sanitized process";
  const TempDir dir;
  const fs::path targets = dir / "test_targets_bop19.json";
  {
    std::ofstream out(targets);
    out << "[";
    for (int i = 0; i < 600000; ++i) {
      out << (i == 0 ? "" : ", ") << "{\"im_id\": " << i << ", \"inst_count\": 1, \"obj_id\": 1, \"scene_id\": 1}";
    }
    out << "]\n";
  }
  const ChildOutcome outcome = RunWithMemoryLimit(kHeadroom, [&] { return ReadBopTargets(targets).status(); });
  ASSERT_TRUE(outcome.exited) << "the child was killed by signal " << -outcome.exit_code
                              << "; it said: " << outcome.report;
  ASSERT_EQ(outcome.exit_code, 0) << outcome.report;
  EXPECT_EQ(outcome.report.rfind("resource_exhausted: " + targets.string() + ": out of memory", 0), 0u)
      << outcome.report;
}

// The same readers without the limit succeed: the cases above fail for memory, not for content.
TEST(OutOfMemoryTest, TheLargeFilesAreValidWithoutALimit) {
  const TempDir dir;
  BopFixture fixture(dir.path());
  fs::remove(fixture.ScenePath(1) / "scene_gt_info.json");
  WriteLargeSceneGt(fixture.ScenePath(1) / "scene_gt.json", 2000);
  util::Result<BopDataset> dataset = BopDataset::Open(dir.path());
  ASSERT_TRUE(dataset.ok()) << dataset.status().ToString();
  util::Result<BopImageInfo> info = dataset->ImageInfo(1, 0);
  ASSERT_TRUE(info.ok()) << info.status().ToString();
  EXPECT_EQ(info->ground_truth.size(), 2000u);
}

}  // namespace
}  // namespace posevote::io
