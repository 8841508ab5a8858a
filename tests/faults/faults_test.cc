// Fault injection on the posevote command line (issue 22; docs/reliability.md, "Signals and
// write failures"): the real binary in a child process, stopped by SIGINT or SIGTERM at several
// points of `synth` and `eval`, run under a file size limit (RLIMIT_FSIZE, what `ulimit -f`
// sets) and a memory limit (RLIMIT_AS), and two synth writers on one folder. Afterwards
// no file is truncated (every PNG decodes, every JSON parses, every PLY reads, no temporary is
// left) and every refusal has its documented status and message. `train` is not here: it needs
// the torch build, and its Ctrl-C stops after the current epoch (tests/train).
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "posevote/io/ply.h"
#include "posevote/util/check.h"

namespace {
namespace fs = std::filesystem;

struct Limits {
  rlim_t file_size = RLIM_INFINITY;      // RLIMIT_FSIZE, bytes
  rlim_t address_space = RLIM_INFINITY;  // RLIMIT_AS, bytes
  std::vector<std::string> env;          // NAME=VALUE entries added to the child's environment
};

// Every child ends within this time; one still running is killed (SIGKILL) and reported.
constexpr auto kChildTimeout = std::chrono::seconds(120);

// A posevote child process with its stdout and stderr on one pipe.
class Child {
 public:
  explicit Child(const std::vector<std::string>& args, const Limits& limits = {}) {
    int fds[2];
    PV_CHECK(::pipe2(fds, O_CLOEXEC) == 0);
    // The child's environment, prepared before fork (nothing but async-signal-safe calls after).
    std::vector<std::string> environment = limits.env;
    for (char** e = environ; *e != nullptr; ++e) environment.emplace_back(*e);
    std::vector<char*> envp;
    for (std::string& e : environment) envp.push_back(e.data());
    envp.push_back(nullptr);
    std::string exe = POSEVOTE_EXE;
    std::vector<std::string> copy = args;
    std::vector<char*> argv;
    argv.push_back(exe.data());
    for (std::string& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    start_ = std::chrono::steady_clock::now();
    pid_ = ::fork();
    PV_CHECK(pid_ >= 0);
    if (pid_ == 0) {
      ::dup2(fds[1], STDOUT_FILENO);
      ::dup2(fds[1], STDERR_FILENO);
      const auto limit = [](int resource, rlim_t value) {
        if (value == RLIM_INFINITY) return;
        const rlimit r{value, value};
        if (::setrlimit(resource, &r) != 0) ::_exit(126);
      };
      limit(RLIMIT_FSIZE, limits.file_size);
      limit(RLIMIT_AS, limits.address_space);
      ::execve(exe.c_str(), argv.data(), envp.data());  // the first NAME= entry wins: limits.env first
      ::_exit(127);
    }
    ::close(fds[1]);
    fd_ = fds[0];
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;
  ~Child() {
    if (fd_ >= 0) ::close(fd_);
    if (pid_ > 0 && !reaped_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }

  pid_t pid() const { return pid_; }
  const std::string& output() const { return output_; }

  // Reads the output until it contains `text` (true), or the child closes it or 60 s pass (at most
  // until kChildTimeout after the start).
  bool ReadUntil(const std::string& text) {
    const auto end = std::min(std::chrono::steady_clock::now() + std::chrono::seconds(60), start_ + kChildTimeout);
    while (output_.find(text) == std::string::npos) {
      if (fd_ < 0 || std::chrono::steady_clock::now() > end) return false;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      char buffer[4096];
      const ssize_t n = ::read(fd_, buffer, sizeof(buffer));
      if (n <= 0) {
        ::close(fd_);
        fd_ = -1;
      } else {
        output_.append(buffer, static_cast<std::size_t>(n));
      }
    }
    return true;
  }

  void Signal(int signal) const { PV_CHECK(::kill(pid_, signal) == 0); }

  // Waits for the end; the exit status (128 + signal for a process killed by one, as a shell
  // reports it, with killed_by_signal set).
  // A child still running kChildTimeout after its start is killed: timed_out, status 128 + 9.
  int Wait() {
    ReadUntil(std::string(1, '\0'));  // to the end of the output
    int status = 0;
    pid_t done = 0;
    while ((done = ::waitpid(pid_, &status, WNOHANG)) == 0) {
      if (std::chrono::steady_clock::now() > start_ + kChildTimeout) {
        timed_out = true;
        ::kill(pid_, SIGKILL);
        done = ::waitpid(pid_, &status, 0);
        break;
      }
      ::usleep(20'000);
    }
    PV_CHECK(done == pid_);
    reaped_ = true;
    killed_by_signal = WIFSIGNALED(status);
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  bool killed_by_signal = false;
  bool timed_out = false;

 private:
  std::chrono::steady_clock::time_point start_;
  pid_t pid_ = -1;
  int fd_ = -1;
  bool reaped_ = false;
  std::string output_;
};

// Runs posevote to its end: {exit status, output}.
std::pair<int, std::string> RunPosevote(const std::vector<std::string>& args, const Limits& limits = {}) {
  Child child(args, limits);
  const int code = child.Wait();
  EXPECT_FALSE(child.timed_out) << "still running after " << kChildTimeout.count() << " s, killed: " << child.output();
  EXPECT_FALSE(child.killed_by_signal) << "killed by a signal: " << child.output();
  return {code, child.output()};
}

bool Contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

std::string Bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

fs::path TempFolder(const std::string& name) {
  std::string pattern = (fs::temp_directory_path() / ("posevote_faults_" + name + "_XXXXXX")).string();
  PV_CHECK(::mkdtemp(pattern.data()) != nullptr);
  return pattern;
}

// No file under `root` is truncated or temporary: every PNG decodes, every JSON parses, every
// PLY reads. Returns how many files were checked.
int ExpectNoTruncatedFile(const fs::path& root) {
  int checked = 0;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (!entry.is_regular_file()) continue;
    const fs::path& path = entry.path();
    const std::string name = path.filename().string();
    EXPECT_FALSE(Contains(name, ".tmp.")) << "a temporary file is left: " << path;
    if (path.extension() == ".png") {
      EXPECT_FALSE(cv::imread(path.string(), cv::IMREAD_UNCHANGED).empty()) << "does not decode: " << path;
    } else if (path.extension() == ".json") {
      EXPECT_TRUE(nlohmann::json::accept(Bytes(path))) << "does not parse: " << path;
    } else if (path.extension() == ".ply") {
      EXPECT_TRUE(posevote::io::ReadPly(path).ok()) << "does not read: " << path;
    }
    ++checked;
  }
  return checked;
}

// Every file under `root` but the lock file (it holds the writer's pid), with its bytes.
std::map<std::string, std::string> Files(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (entry.is_regular_file() && entry.path().filename() != ".posevote_synth.lock") {
      files[fs::relative(entry.path(), root).string()] = Bytes(entry.path());
    }
  }
  return files;
}

std::vector<std::string> SynthArgs(const fs::path& out) {
  return {"synth", "--out", out.string(), "--scenes", "4", "--frames", "2", "--width", "160", "--height", "120",
          "--seed", "3"};
}

// The dataset of SynthArgs, written once without interruption.
const fs::path& Reference() {
  static const fs::path root = [] {
    const fs::path dir = TempFolder("reference");
    const auto [code, output] = RunPosevote(SynthArgs(dir));
    EXPECT_EQ(code, 0) << output;
    return dir;
  }();
  return root;
}

// A header-only BOP'19 results CSV (no estimates: eval scores zeros).
fs::path EmptyResults() {
  static const fs::path path = [] {
    const fs::path p = TempFolder("results") / "empty_results.csv";
    std::ofstream(p) << "scene_id,im_id,obj_id,score,R,t,time\n";
    return p;
  }();
  return path;
}

std::string SignalMessage(int signal) {
  return signal == SIGINT ? "posevote: interrupted by SIGINT, " : "posevote: terminated by SIGTERM, ";
}

struct SignalPoint {
  int signal;
  std::string after;  // the output line the signal follows ("" : once the record exists)
};

TEST(Faults, SynthStopsCleanlyOnSignalsAndResumesToTheSameDataset) {
  const std::map<std::string, std::string> expected = Files(Reference());
  ASSERT_GT(expected.size(), 40u);
  const std::vector<SignalPoint> points = {
      {SIGTERM, ""}, {SIGINT, "scene 1/4"}, {SIGTERM, "scene 2/4"}, {SIGINT, "scene 3/4"}};
  for (const SignalPoint& point : points) {
    SCOPED_TRACE(SignalMessage(point.signal) + " after '" + point.after + "'");
    const fs::path root = TempFolder("synth_signal");
    Child child(SynthArgs(root));
    if (point.after.empty()) {
      // While the models are written: as soon as the record says the run has started.
      const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(60);
      while (!fs::exists(root / "posevote_dataset.json") && std::chrono::steady_clock::now() < end) {
        ::usleep(1000);
      }
    } else {
      ASSERT_TRUE(child.ReadUntil(point.after)) << child.output();
    }
    child.Signal(point.signal);
    EXPECT_EQ(child.Wait(), 128 + point.signal) << child.output();
    EXPECT_FALSE(child.killed_by_signal) << "the handler did not run: " << child.output();
    EXPECT_TRUE(Contains(child.output(), SignalMessage(point.signal))) << child.output();
    EXPECT_GT(ExpectNoTruncatedFile(root), 1);
    const nlohmann::json record = nlohmann::json::parse(Bytes(root / "posevote_dataset.json"));
    EXPECT_EQ(record["complete"], false);

    // The readers refuse the incomplete dataset (bad data: 1); synth without --resume is a
    // usage error (2); --resume finishes it, byte for byte the uninterrupted dataset.
    const auto [eval_code, eval_output] = RunPosevote({"eval", "--dataset", root.string(), "--results", EmptyResults().string()});
    EXPECT_EQ(eval_code, 1) << eval_output;
    EXPECT_TRUE(Contains(eval_output, (root / "posevote_dataset.json").string() + ": the dataset is incomplete"))
        << eval_output;
    const auto [again_code, again_output] = RunPosevote(SynthArgs(root));
    EXPECT_EQ(again_code, 2) << again_output;
    std::vector<std::string> resume = SynthArgs(root);
    resume.push_back("--resume");
    const auto [resume_code, resume_output] = RunPosevote(resume);
    EXPECT_EQ(resume_code, 0) << resume_output;
    EXPECT_TRUE(Files(root) == expected) << "the resumed dataset differs from the uninterrupted one";
    fs::remove_all(root);
  }
}

TEST(Faults, EvalStopsCleanlyOnSignals) {
  // During the run (at its first output) and while scoring and writing (after the run's summary
  // line): the outputs present afterwards are whole, no temporary is left.
  const std::vector<SignalPoint> points = {{SIGINT, "eval: ran "}, {SIGTERM, "eval: ran "}};
  // Scoring and writing take only tens of ms after the summary line, so eval may finish before the
  // signal lands: such a run must have whole outputs too, and it is tried again (up to 8 times)
  // until one run is stopped by the signal.
  for (const SignalPoint& point : points) {
    SCOPED_TRACE(SignalMessage(point.signal) + " after '" + point.after + "'");
    bool stopped = false;
    for (int attempt = 0; attempt < 8 && !stopped; ++attempt) {
      const fs::path out = TempFolder("eval_signal");
      Child child({"eval", "--dataset", Reference().string(), "--config",
                   std::string(POSEVOTE_SOURCE_DIR) + "/configs/oracle.yaml", "--overlays", "8", "--out", out.string()});
      ASSERT_TRUE(child.ReadUntil(point.after)) << child.output();
      child.Signal(point.signal);
      const int code = child.Wait();
      EXPECT_FALSE(child.killed_by_signal) << child.output();
      if (code == 0) {  // finished first
        ExpectNoTruncatedFile(out);
        fs::remove_all(out);
        continue;
      }
      stopped = true;
      EXPECT_EQ(code, 128 + point.signal) << child.output();
      EXPECT_TRUE(Contains(child.output(), SignalMessage(point.signal))) << child.output();
      ExpectNoTruncatedFile(out);
      fs::remove_all(out);
    }
    EXPECT_TRUE(stopped) << "eval finished before the signal in every attempt";
  }
}

TEST(Faults, FileSizeLimitIsAWriteErrorNamingTheFile) {
  // synth: 16 KiB is less than a model's PLY; the record (written first) fits.
  const fs::path root = TempFolder("fsize_synth");
  Limits limits;
  limits.file_size = 16 * 1024;
  const auto [code, output] = RunPosevote(SynthArgs(root), limits);
  EXPECT_EQ(code, 1) << output;
  EXPECT_TRUE(Contains(output, "error: io_error: " + root.string() + "/")) << output;
  EXPECT_TRUE(Contains(output, ": cannot write: File too large")) << output;
  ExpectNoTruncatedFile(root);
  EXPECT_EQ(nlohmann::json::parse(Bytes(root / "posevote_dataset.json"))["complete"], false);
  fs::remove_all(root);

  // eval: eval.json (tens of KiB) cannot be written under 8 KiB.
  const fs::path out = TempFolder("fsize_eval");
  limits.file_size = 8 * 1024;
  const auto [eval_code, eval_output] =
      RunPosevote({"eval", "--dataset", Reference().string(), "--results", EmptyResults().string(), "--out", out.string()},
          limits);
  EXPECT_EQ(eval_code, 1) << eval_output;
  EXPECT_TRUE(Contains(eval_output, "error: " + out.string() + "/eval.json: cannot write: File too large")) << eval_output;
  ExpectNoTruncatedFile(out);
  EXPECT_FALSE(fs::exists(out / "eval.json"));
  fs::remove_all(out);
}

// Out of memory while a file is read is an error naming the file, status 1, never an abort
// (status 134): eval of a copy of the reference dataset whose scene_gt.json is a valid JSON
// array of 24 million numbers (48 MB; over 0.5 GB parsed), under a 768 MiB address-space limit.
// The unchanged copy is scored under the same limit first (this eval starts at 500 MiB under
// `ulimit -v` and fails to map its libraries at 300 MiB), so the limit leaves room for the work.
TEST(Faults, MemoryLimitIsAnErrorNamingTheFile) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "a sanitizer reserves terabytes of shadow address space: no RLIMIT_AS run can start";
#endif
  constexpr rlim_t kAddressSpace = rlim_t{768} << 20;
  Limits limits;
  limits.address_space = kAddressSpace;
  // OpenBLAS's worker threads retry a failed allocation forever, and its exit waits for them
  // (docs/reliability.md): one thread, so that the limit tests posevote, not OpenBLAS.
  limits.env = {"OPENBLAS_NUM_THREADS=1", "POSEVOTE_THREADS=1"};
  const fs::path out = TempFolder("memory_eval");
  const std::vector<std::string> eval = {"eval", "--dataset", (out / "data").string(), "--results",
                                         EmptyResults().string(), "--out", (out / "eval").string(), "--no-vsd"};
  fs::copy(Reference(), out / "data", fs::copy_options::recursive);
  {
    const auto [code, output] = RunPosevote(eval, limits);
    ASSERT_EQ(code, 0) << output;
  }
  const fs::path scene_gt = out / "data" / "test" / "000000" / "scene_gt.json";
  {
    std::string big = "[";
    big.reserve(48u << 20);
    for (int i = 0; i < 24'000'000; ++i) big += "0,";
    big.back() = ']';
    std::ofstream(scene_gt, std::ios::binary) << big;
  }
  const auto [code, output] = RunPosevote(eval, limits);
  EXPECT_EQ(code, 1) << output;
  EXPECT_TRUE(Contains(output, scene_gt.string())) << output;
  EXPECT_TRUE(Contains(output, "out of memory")) << output;
  fs::remove_all(out);
}

TEST(Faults, TwoSynthWritersOnOneFolder) {
  const fs::path root = TempFolder("two_writers");
  Child first(SynthArgs(root));
  ASSERT_TRUE(first.ReadUntil("scene 1/4")) << first.output();
  // Held still (SIGSTOP) while the others try, so that it cannot finish first; its lock stays.
  first.Signal(SIGSTOP);
  for (const char* extra : {"", "--overwrite"}) {
    std::vector<std::string> args = SynthArgs(root);
    if (*extra != '\0') args.push_back(extra);
    const auto [code, output] = RunPosevote(args);
    EXPECT_EQ(code, 1) << output;
    EXPECT_TRUE(Contains(output, root.string() + ": another writer is writing this dataset (")) << output;
    EXPECT_TRUE(Contains(output, "(pid " + std::to_string(first.pid()) + ")")) << output;
  }
  first.Signal(SIGCONT);
  EXPECT_EQ(first.Wait(), 0) << first.output();
  EXPECT_TRUE(Files(root) == Files(Reference())) << "the first writer's dataset was disturbed";
  ExpectNoTruncatedFile(root);
  fs::remove_all(root);
}

}  // namespace
