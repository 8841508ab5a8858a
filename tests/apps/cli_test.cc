// The posevote command line, run as a user would: real binary, real plugin libraries, real
// files. Each case checks the exit code and the exact diagnostics a person would read.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "posevote/util/thread_policy.h"
#include "posevote/geometry/keypoints.h"
#include "posevote/geometry/mesh.h"
#include "posevote/io/keypoints.h"
#include "posevote/io/ply.h"
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "../eval/bop_scene_fixture.h"
#include "cli_run.h"
#include "posevote/io/results.h"
#include "posevote/plugin/manifest.h"
#include "posevote/util/sha256.h"
#include "posevote/util/strings.h"

namespace {

namespace geometry = posevote::geometry;
namespace io = posevote::io;
namespace util = posevote::util;
using posevote::Points3d;

using posevote::testing::CliRun;
using posevote::testing::Contains;
using posevote::testing::Posevote;

std::string Data(const std::string& name) { return std::string(POSEVOTE_SOURCE_DIR) + "/tests/apps/data/" + name; }
std::string Config(const std::string& name) { return std::string(POSEVOTE_SOURCE_DIR) + "/configs/" + name; }

TEST(Cli, ShippedOracleConfigChecks) {
  const CliRun r = Posevote("check-config " + Config("oracle.yaml"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "ok (predictor predictor/oracle, voter voter/wvwv, solver solver/kabsch)")) << r.output;
}

TEST(Cli, VoterSwapIsOneOverride) {
  const CliRun r = Posevote("check-config " + Config("oracle.yaml") +
                         " --set voter.type=voter/meanshift --set voter.params.bandwidth_m=0.05");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "voter voter/meanshift")) << r.output;
}

TEST(Cli, AllErrorsOfAFileAreReportedWithPositions) {
  const std::string file = Data("bad_keys.yaml");
  const CliRun r = Posevote("check-config " + file);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, file + ":2:26: error: preprocess.num_points:")) << r.output;
  EXPECT_TRUE(Contains(r.output, file + ":2:31: error: preprocess.sed:")) << r.output;
  EXPECT_TRUE(Contains(r.output, "did you mean 'seed'?")) << r.output;
  EXPECT_TRUE(Contains(r.output, file + ":3:19: error: predictor.type:")) << r.output;
  EXPECT_TRUE(Contains(r.output, "did you mean 'predictor/oracle'?")) << r.output;
}

TEST(Cli, CompositionNamesBothStages) {
  const CliRun r = Posevote("check-config --compose " + Data("directions_to_meanshift.yaml"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "'voter/meanshift' (voter) needs 'offset_magnitude', which 'predictor/oracle' "
                                 "(predictor) does not provide"))
      << r.output;
}

// Plain check-config makes the composition checks from the manifests' capabilities, with the
// same messages and status as --compose (which creates the stages).
TEST(Cli, CheckConfigRefusesStagesThatDoNotFitFromTheManifests) {
  const std::string error =
      "error: voter: 'voter/meanshift' (voter) needs 'offset_magnitude', which 'predictor/oracle' (predictor) does "
      "not provide; it provides: labels, offsets, confidence";
  for (const std::string flag : {"", "--compose "}) {
    CliRun r = Posevote("check-config " + flag + Data("directions_to_meanshift.yaml"));
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_TRUE(Contains(r.output, error)) << r.output;
    // instances.max > 1 clusters the centers: predictor/oracle gives them only with center: true.
    r = Posevote("check-config " + flag + Config("oracle.yaml") +
                 " --set instances.max=3 --set predictor.params.center=false");
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_TRUE(Contains(r.output, "error: instances.max: instances.max 3 clusters the predicted object centers, which "
                                   "needs 'center'; 'predictor/oracle' (predictor) does not provide it"))
        << r.output;
  }
  const CliRun r = Posevote("check-config " + Config("oracle.yaml"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "; the stages fit (checked from their manifests; --compose also creates them)"))
      << r.output;
}

TEST(Cli, DuplicateKeyIsAnError) {
  const CliRun r = Posevote("check-config " + Data("duplicate.yaml"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, Data("duplicate.yaml") + ":4:1: error:")) << r.output;
  EXPECT_TRUE(Contains(r.output, "voter")) << r.output;
}

TEST(Cli, MissingFileIsNamed) {
  const CliRun r = Posevote("check-config /nonexistent/pipeline.yaml");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "/nonexistent/pipeline.yaml")) << r.output;
}

// A manifest lists a plugin's cross-field rules; check-config runs them (opening the library of
// a plugin whose rule it checks) and reports a broken one where it was written, exit 2: a nested
// component's rule in a file (fusion/dftr: heads divides dim), a predictor's rule from --set
// (predictor/learned: precision bf16 needs device cpu).
TEST(Cli, CheckConfigRunsThePluginsCrossFieldRules) {
#ifndef POSEVOTE_WITH_TORCH
  GTEST_SKIP() << "posevote was built without LibTorch (both rules are learned plugins')";
#endif
  const std::string file = Data("dftr_heads_rule.yaml");
  CliRun r = Posevote("check-config " + file);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, file + ":15:64: error: predictor.params.fusion[0].params.heads: heads (3) must "
                                 "divide dim (128)"))
      << r.output;
  // (A config that keeps the rules passes them: `run --config dftr-tiny.yaml` below.)
  r = Posevote("check-config " + Config("dftr-tiny.yaml") +
               " --set predictor.params.device=cuda --set predictor.params.precision=bf16");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "--set:2:28: error: predictor.params.precision: precision bf16 is implemented for "
                                 "device cpu only, got device cuda"))
      << r.output;
}

TEST(Cli, BadOverrideIsReported) {
  const CliRun r = Posevote("check-config " + Config("oracle.yaml") + " --set voter.params.top_k=0.5");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "--set:1:")) << r.output;
  EXPECT_TRUE(Contains(r.output, "voter.params.top_k")) << r.output;
}

TEST(Cli, DumpConfigFillsDefaultsAndReadsBack) {
  const CliRun first = Posevote("dump-config " + Config("oracle.yaml"));
  ASSERT_EQ(first.exit_code, 0) << first.output;
  EXPECT_TRUE(Contains(first.output, "bandwidth_m") || Contains(first.output, "robust")) << first.output;
  EXPECT_TRUE(Contains(first.output, "magnitude_noise")) << first.output;
  const auto path = std::filesystem::temp_directory_path() / "posevote_cli_dump.yaml";
  std::ofstream(path) << first.output;
  const CliRun second = Posevote("dump-config " + path.string());
  ASSERT_EQ(second.exit_code, 0) << second.output;
  EXPECT_EQ(first.output, second.output);
  std::filesystem::remove(path);
}

TEST(Cli, PluginsListsKeysLibrariesAndParams) {
  const CliRun r = Posevote("plugins --params");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* key : {"predictor/oracle", "voter/wvwv", "voter/meanshift", "voter/ransac", "solver/kabsch",
                          "refiner/ceres", "refiner/icp"}) {
    EXPECT_TRUE(Contains(r.output, key)) << key << "\n" << r.output;
  }
  EXPECT_TRUE(Contains(r.output, "libposevote_voting.so")) << r.output;
  EXPECT_TRUE(Contains(r.output, "angular_noise_deg")) << r.output;
  const CliRun json = Posevote("plugins --json --kind voter");
  ASSERT_EQ(json.exit_code, 0) << json.output;
  const auto parsed = nlohmann::json::parse(json.output);
  ASSERT_TRUE(parsed.is_array());
  for (const auto& entry : parsed) EXPECT_EQ(entry["key"].get<std::string>().rfind("voter/", 0), 0u);
}

// A plugin folder made by the test (mkdtemp: mode 0700, the user's) holding a copy of a test
// fixture library and its manifest (alpha's manifest, naming the copy and, unless `sha256` is
// given, its hash), and a config naming the folder in plugin_path whose voter comes from it.
class PluginFolder {
 public:
  explicit PluginFolder(const std::string& library, const std::string& sha256 = "") {
    std::string pattern = (std::filesystem::temp_directory_path() / "posevote_cli_plugins_XXXXXX").string();
    if (mkdtemp(pattern.data()) == nullptr) std::abort();
    dir_ = pattern;
    const std::string name = std::filesystem::path(library).filename().string();
    std::filesystem::copy_file(library, dir_ / name);
    std::ifstream in(std::string(POSEVOTE_FIXTURE_ALPHA_MANIFEST), std::ios::binary);
    std::string manifest((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const auto replace = [&](const std::string& from, const std::string& to) {
      manifest.replace(manifest.find(from), from.size(), to);
    };
    replace("library: libposevote_alpha.so", "library: " + name);
    const std::size_t hash = manifest.find("sha256: ") + 8;  // the value, to the end of its line
    manifest.replace(hash, manifest.find('\n', hash) - hash,
                     "\"" + (sha256.empty() ? util::Sha256OfFile(dir_ / name).value() : sha256) + "\"");
    std::ofstream(dir_ / (name.substr(0, name.size() - 3) + ".manifest.yaml")) << manifest;
    std::ofstream(config()) << "posevote: 1\nplugin_path: [" << dir_.string()
                            << "]\npredictor: {type: predictor/oracle}\nvoter: {type: voter/mean}\n";
  }
  ~PluginFolder() {
    std::error_code ignored;
    std::filesystem::permissions(dir_, std::filesystem::perms::owner_all, ignored);
    std::filesystem::remove_all(dir_, ignored);
  }
  std::string dir() const { return dir_.string(); }
  std::string config() const { return (dir_ / "pipeline.yaml").string(); }

 private:
  std::filesystem::path dir_;
};

// Listing plugins and validating a config read manifests only: a library whose constructor calls
// _exit(42), in a folder the config names, does not run; composing the pipeline opens it.
TEST(Cli, PluginCodeRunsOnlyWhenAPipelineIsComposed) {
  const PluginFolder folder(POSEVOTE_FIXTURE_EXIT42);
  CliRun r = Posevote("check-config " + folder.config());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "ok (predictor predictor/oracle, voter voter/mean, solver solver/kabsch); the "
                                 "stages fit (checked from their manifests"))
      << r.output;
  r = Posevote("dump-config " + folder.config());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "min_points: 1")) << r.output;
  r = Posevote("plugins --params --plugin-path " + folder.dir());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "voter/mean  " + folder.dir() + "/libposevote_exit42.so")) << r.output;
  EXPECT_TRUE(Contains(r.output, "fewest points that can be voted")) << r.output;
  r = Posevote("check-config --compose " + folder.config());
  EXPECT_EQ(r.exit_code, 42) << r.output;

  // Stages that do not fit are refused from the manifests alone: alpha's voter/mean needs the
  // offsets' lengths, which predictor/oracle does not give with directions_only (exit 2, not 42).
  const std::string directions = folder.dir() + "/directions.yaml";
  std::ofstream(directions) << "posevote: 1\nplugin_path: [" << folder.dir()
                            << "]\npredictor: {type: predictor/oracle, params: {directions_only: true}}\n"
                               "voter: {type: voter/mean}\n";
  r = Posevote("check-config " + directions);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "error: voter: 'voter/mean' (voter) needs 'offset_magnitude', which "
                                 "'predictor/oracle' (predictor) does not provide; it provides: labels, offsets, "
                                 "confidence"))
      << r.output;

  // A manifest without capabilities (as written before they were recorded): the config is still
  // validated, and the stages it describes are named as not checked.
  const std::string manifest_path = folder.dir() + "/libposevote_exit42.manifest.yaml";
  auto manifest = posevote::plugin::ReadManifest(manifest_path);
  ASSERT_TRUE(manifest.ok()) << manifest.status().ToString();
  for (posevote::plugin::ManifestPlugin& plugin : manifest->plugins) plugin.capabilities = {};
  std::ofstream(manifest_path) << posevote::plugin::EmitManifest(*manifest);
  r = Posevote("check-config " + directions);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "; not checked whether these stages fit the others, their manifests record no "
                                 "capabilities (written by an older posevote_plugin_manifest, or the plugin declares "
                                 "none; rebuild the plugin, or run check-config --compose): voter (voter/mean, " +
                                     folder.dir() + "/libposevote_exit42.so)"))
      << r.output;
}

TEST(Cli, UntrustedPluginFoldersAreRefusedWithTheReason) {
  const PluginFolder folder(POSEVOTE_FIXTURE_ALPHA);
  std::filesystem::permissions(folder.dir(), std::filesystem::perms::all);
  CliRun r = Posevote("plugins --plugin-path " + folder.dir());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "error: plugin folder '" + folder.dir() +
                                     "': not trusted: writable by group (mode 0777); make it writable by its owner "
                                     "only (chmod go-w); set POSEVOTE_ALLOW_UNTRUSTED_PLUGINS=1 to load it anyway"))
      << r.output;
  EXPECT_FALSE(Contains(r.output, "voter/mean  ")) << r.output;
  r = Posevote("check-config " + folder.config());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "not trusted: writable by group (mode 0777)")) << r.output;
  r = Posevote("--allow-untrusted-plugins plugins --plugin-path " + folder.dir());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "voter/mean  " + folder.dir() + "/libposevote_alpha.so")) << r.output;

  r = Posevote("plugins", "POSEVOTE_PLUGIN_PATH=plugins");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "error: plugin folder 'plugins': not trusted: not an absolute path (a relative entry "
                                 "would resolve against the current directory)"))
      << r.output;
}

TEST(Cli, ALibraryThatDoesNotMatchItsManifestIsRefusedWhenComposed) {
  const PluginFolder folder(POSEVOTE_FIXTURE_ALPHA, std::string(64, 'f'));
  CliRun r = Posevote("check-config " + folder.config());
  EXPECT_EQ(r.exit_code, 0) << r.output;  // the manifest alone is consistent
  r = Posevote("check-config --compose " + folder.config());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "error: voter: creating 'voter/mean': plugin library '" + folder.dir() +
                                     "/libposevote_alpha.so': does not match its manifest '" + folder.dir() +
                                     "/libposevote_alpha.manifest.yaml': the file's sha256 is "))
      << r.output;
  EXPECT_TRUE(Contains(r.output, ", the manifest says " + std::string(64, 'f'))) << r.output;
  // Allowed, the library is opened and its voter created; it reports what its manifest declares
  // (keypoints, which solver/kabsch needs), so the pipeline composes.
  r = Posevote("--allow-untrusted-plugins check-config --compose " + folder.config());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(Contains(r.output, "does not match its manifest")) << r.output;
  EXPECT_TRUE(Contains(r.output, "; stages composed")) << r.output;
}

#ifdef POSEVOTE_WITH_TORCH
TEST(Cli, DoctorReportsOpenBlasAndTheThreadPolicy) {
  // util::DefaultThreadPolicy (util/thread_policy.h): torch and OpenBLAS on every core, libgomp's
  // and OpenBLAS's idle threads sleeping soon; each part from the environment when it is set
  // there. Started without the load-time variables, the executable starts itself again with them
  // (the .preinit_array entry), so what doctor reports is what libgomp and OpenBLAS read.
  const std::string clean = "env -u OMP_WAIT_POLICY -u OPENBLAS_THREAD_TIMEOUT -u POSEVOTE_LOAD_TIME_DEFAULTS "
                            "-u POSEVOTE_KEEP_LIBRARY_DEFAULTS -u OMP_NUM_THREADS -u POSEVOTE_THREADS "
                            "-u POSEVOTE_TORCH_THREADS";
  const CliRun r = Posevote("doctor --json --matmul-size 256", clean);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto doc = nlohmann::json::parse(r.output);
  EXPECT_TRUE(Contains(doc["blas"]["library"].get<std::string>(), "openblas")) << r.output;
  const int cores = static_cast<int>(std::thread::hardware_concurrency());
  const util::ThreadPolicy defaults = util::DefaultThreadPolicy(cores);
  EXPECT_EQ(doc["threads"]["blas"].get<int>(), cores) << r.output;
  EXPECT_EQ(doc["threads"]["torch_intraop"].get<int>(), defaults.torch_threads) << r.output;
  EXPECT_EQ(doc["threads"]["openmp_max"].get<int>(), defaults.torch_threads) << r.output;
  EXPECT_EQ(doc["threads"]["omp_wait_policy"].get<std::string>(), util::kDefaultOmpWaitPolicy) << r.output;
  EXPECT_EQ(doc["threads"]["openblas_thread_timeout"].get<std::string>(), util::kDefaultOpenblasThreadTimeout)
      << r.output;
  EXPECT_EQ(doc["threads"]["policy"]["torch"].get<std::string>(), "default") << r.output;
  EXPECT_EQ(doc["threads"]["policy"]["omp_wait_policy"].get<std::string>(), "default") << r.output;
  EXPECT_EQ(doc["threads"]["policy"]["openblas_thread_timeout"].get<std::string>(), "default") << r.output;

  // POSEVOTE_KEEP_LIBRARY_DEFAULTS: no restart, the libraries' own defaults.
  const CliRun kept = Posevote("doctor --json --matmul-size 16", clean + " POSEVOTE_KEEP_LIBRARY_DEFAULTS=1");
  ASSERT_EQ(kept.exit_code, 0) << kept.output;
  const auto kept_doc = nlohmann::json::parse(kept.output);
  EXPECT_EQ(kept_doc["threads"]["omp_wait_policy"].get<std::string>(), "unset") << kept.output;
  EXPECT_EQ(kept_doc["threads"]["policy"]["openblas_thread_timeout"].get<std::string>(), "library default")
      << kept.output;
  EXPECT_GT(doc["matmul"]["gflops"].get<double>(), 0.0);

  // Each part from the environment instead (OMP_NUM_THREADS, as torchrun sets it, for torch's).
  const CliRun set =
      Posevote("doctor --json --matmul-size 16", clean + " OMP_WAIT_POLICY=PASSIVE POSEVOTE_THREADS=1 OMP_NUM_THREADS=2");
  ASSERT_EQ(set.exit_code, 0) << set.output;
  const auto set_doc = nlohmann::json::parse(set.output);
  EXPECT_EQ(set_doc["threads"]["blas"].get<int>(), 1) << set.output;
  EXPECT_EQ(set_doc["threads"]["torch_intraop"].get<int>(), 2) << set.output;
  EXPECT_EQ(set_doc["threads"]["omp_wait_policy"].get<std::string>(), "PASSIVE") << set.output;
  EXPECT_EQ(set_doc["threads"]["policy"]["omp_wait_policy"].get<std::string>(), "OMP_WAIT_POLICY") << set.output;
  EXPECT_EQ(set_doc["threads"]["policy"]["torch"].get<std::string>(), "OMP_NUM_THREADS") << set.output;
  EXPECT_EQ(set_doc["threads"]["policy"]["blas"].get<std::string>(), "POSEVOTE_THREADS") << set.output;
}
#endif

#ifdef POSEVOTE_WITH_TORCH
// The executable links no LibTorch: only the commands that need it open it, through
// libposevote_cli_torch.so (apps/torch_commands.h). LD_DEBUG=files makes the dynamic loader name
// every library it opens; without the library the torch commands exit 2 and say why.
TEST(Cli, OnlyTorchCommandsLoadLibTorch) {
  const auto opened = [](const std::string& output) {
    std::vector<std::string> files;
    for (const std::string& line : util::Split(output, '\n')) {
      const std::size_t at = line.find("file=");
      if (at != std::string::npos) files.push_back(line.substr(at + 5, line.find_first_of(" ;", at) - at - 5));
    }
    return files;
  };
  const auto any_of = [](const std::vector<std::string>& files, const std::string& part) {
    return std::any_of(files.begin(), files.end(), [&](const std::string& f) { return Contains(f, part); });
  };
  const CliRun help = Posevote("--help", "LD_DEBUG=files");
  ASSERT_EQ(help.exit_code, 0) << help.output;
  const std::vector<std::string> help_files = opened(help.output);
  ASSERT_TRUE(any_of(help_files, "libposevote_core.so")) << help.output;  // LD_DEBUG took effect
  // The BLAS trap fix (docs/blas.md): OpenBLAS is the first library the executable needs.
  EXPECT_TRUE(Contains(help_files.front(), "libopenblas")) << help.output;
  for (const char* torch : {"libc10", "libtorch", "libposevote_nn", "libposevote_cli_torch"}) {
    EXPECT_FALSE(any_of(help_files, torch)) << torch << " loaded by posevote --help:\n" << help.output;
  }
  const CliRun doctor = Posevote("doctor --matmul-size 16", "LD_DEBUG=files");
  ASSERT_EQ(doctor.exit_code, 0) << doctor.output;
  const std::vector<std::string> doctor_files = opened(doctor.output);
  EXPECT_TRUE(any_of(doctor_files, "libposevote_cli_torch.so")) << doctor.output;
  EXPECT_TRUE(any_of(doctor_files, "libc10")) << doctor.output;

  const std::string missing = "/nonexistent/libposevote_cli_torch.so";
  const CliRun train = Posevote("train --config " + Config("oracle.yaml") + " --dataset " + std::string(POSEVOTE_SOURCE_DIR) +
                                    "/tests --out /tmp/posevote_cli_no_torch_library",
                                "POSEVOTE_CLI_TORCH_LIBRARY=" + missing);
  EXPECT_EQ(train.exit_code, 2) << train.output;
  EXPECT_TRUE(Contains(train.output, "error: train: cannot load posevote's LibTorch commands library: " + missing +
                                         ": cannot open shared object file"))
      << train.output;
  EXPECT_FALSE(std::filesystem::exists("/tmp/posevote_cli_no_torch_library"));

  // The plugins' trust rule holds for the library too: a copy in a folder others may write to is
  // refused, naming the folder and the reason.
  const auto library = std::find_if(doctor_files.begin(), doctor_files.end(),
                                    [](const std::string& f) { return Contains(f, "libposevote_cli_torch.so"); });
  ASSERT_NE(library, doctor_files.end());
  const std::filesystem::path open_folder = std::filesystem::temp_directory_path() / "posevote_cli_untrusted_torch";
  std::filesystem::remove_all(open_folder);
  std::filesystem::create_directories(open_folder);
  std::filesystem::permissions(open_folder, std::filesystem::perms::all);
  const std::filesystem::path copy = open_folder / "libposevote_cli_torch.so";
  std::filesystem::copy_file(*library, copy);
  const CliRun untrusted = Posevote("doctor --matmul-size 16", "POSEVOTE_CLI_TORCH_LIBRARY=" + copy.string());
  EXPECT_EQ(untrusted.exit_code, 2) << untrusted.output;
  EXPECT_TRUE(Contains(untrusted.output, "'" + open_folder.string() + "': not trusted: writable by group"))
      << untrusted.output;
  std::filesystem::remove_all(open_folder);
}
#endif

TEST(Cli, VoteBenchWritesOneRowPerCombination) {
  const auto out = std::filesystem::temp_directory_path() / "posevote_cli_vote_bench";
  std::filesystem::remove_all(out);
  const std::string json = (out / "rows.json").string();
  const CliRun r = Posevote("vote-bench --config " + Config("oracle.yaml") +
                            " --voters wvwv,voter/ransac --noise-deg 0,5 --outliers 0,0.3 --points 300 --frames 1 "
                            "--out " + out.string() + " --json " + json);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(json);
  const auto doc = nlohmann::json::parse(in);
  ASSERT_EQ(doc["rows"].size(), 2u * 2u * 2u) << doc.dump(1);
  for (const auto& row : doc["rows"]) {
    EXPECT_EQ(row["points"].get<int>(), 300);
    EXPECT_EQ(row["failures"].get<int>(), 0);
    // Zero noise and no outliers: every voter recovers the keypoints (float storage of the votes
    // limits this to micrometres).
    if (row["noise_deg"].get<double>() == 0.0 && row["outliers"].get<double>() == 0.0) {
      EXPECT_LT(row["kp_err_mean_mm"].get<double>(), 0.01) << row.dump();
    }
  }
  EXPECT_TRUE(std::filesystem::exists(out / "vote_bench.csv"));
  EXPECT_TRUE(std::filesystem::exists(out / "error_vs_outliers.png"));
  EXPECT_TRUE(Contains(r.output, "voter/ransac")) << r.output;
  std::filesystem::remove_all(out);
}

// Issue #3's accuracy criterion, in the condition WVWV is designed for: 5° angular noise, no
// outliers, and confidences that fall with the error (what a trained network's confidence head
// learns; the oracle's `confidence: error` model), default top_k 80, against exact blurring
// MeanShift on the same votes. With uniform confidences WVWV is 1.5–3× worse by construction
// (tests/voting/wvwv_test.cc, AngularNoiseErrorAgainstMeanShift, derives and pins that).
// Three frames of ~4 objects × 9 keypoints; measured ratio ≈ 0.6, so 1.1 has a wide margin.
TEST(Cli, VoteBenchWvwvWithinTenPercentOfMeanShiftAtFiveDegrees) {
  const auto out = std::filesystem::temp_directory_path() / "posevote_cli_vote_bench_accuracy";
  std::filesystem::remove_all(out);
  const std::string json = (out / "rows.json").string();
  const CliRun r = Posevote("vote-bench --config " + Config("oracle.yaml") +
                            " --voters wvwv,meanshift --noise-deg 5 --outliers 0 --points 2000 --frames 3 "
                            "--out " + out.string() + " --json " + json);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(json);
  const auto doc = nlohmann::json::parse(in);
  ASSERT_EQ(doc["rows"].size(), 2u) << doc.dump(1);
  double wvwv = -1, meanshift = -1;
  for (const auto& row : doc["rows"]) {
    EXPECT_EQ(row["failures"].get<int>(), 0) << row.dump();
    (row["voter"].get<std::string>() == "voter/wvwv" ? wvwv : meanshift) = row["kp_err_mean_mm"].get<double>();
  }
  ASSERT_GT(wvwv, 0) << doc.dump(1);
  ASSERT_GT(meanshift, 0) << doc.dump(1);
  EXPECT_LE(wvwv, 1.1 * meanshift) << "wvwv " << wvwv << " mm, meanshift " << meanshift << " mm";
  std::filesystem::remove_all(out);
}

TEST(Cli, VoteBenchRejectsUnknownVoters) {
  const CliRun r = Posevote("vote-bench --config " + Config("oracle.yaml") + " --voters wvwv,frobnicate --frames 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "unknown plugin 'voter/frobnicate'")) << r.output;
}

// `posevote eval` on a rendered BOP dataset (tests/eval/bop_scene_fixture.h) with result CSVs
// written by io::WriteBopResults.
TEST(Cli, EvalOfGroundTruthResultsIsPerfect) {
  posevote::io::testing::TempDir dir;
  const posevote::eval::testing::BopSceneFixture fixture(dir / "dataset");
  const std::string csv = (dir / "gt_fixture-test.csv").string();
  ASSERT_TRUE(posevote::io::WriteBopResults(csv, fixture.GroundTruthResults()).ok());
  const std::string json = (dir / "scores.json").string();
  const CliRun r = Posevote("eval --dataset " + fixture.root().string() + " --split test --results " + csv +
                            " --json " + json + " --out " + (dir / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "all (pooled)")) << r.output;
  EXPECT_TRUE(Contains(r.output, "average (per object)")) << r.output;
  EXPECT_TRUE(Contains(r.output, "AR = 1.0000")) << r.output;
  std::ifstream in(json);
  const auto doc = nlohmann::json::parse(in);
  EXPECT_EQ(doc["totals"]["ar"].get<double>(), 1.0);
  EXPECT_EQ(doc["totals"]["add_s_auc_all"].get<double>(), 100.0);
  EXPECT_EQ(doc["totals"]["add_or_adds_accuracy_01d"].get<double>(), 1.0);
  EXPECT_EQ(doc["counts"]["instances"].get<int>(), fixture.num_instances());
  EXPECT_EQ(doc["objects"].size(), 3u);
  EXPECT_EQ(doc["bop"]["vsd"].size(), 10u);
  EXPECT_EQ(doc["instances"].size(), static_cast<std::size_t>(fixture.num_instances()));
  const cv::Mat png = cv::imread((dir / "out" / "accuracy_threshold.png").string());
  EXPECT_EQ(png.cols, 800);
  EXPECT_EQ(png.rows, 500);
}

TEST(Cli, EvalOfAPerturbedEstimateDrops) {
  posevote::io::testing::TempDir dir;
  const posevote::eval::testing::BopSceneFixture fixture(dir / "dataset");
  std::vector<posevote::io::BopResult> results = fixture.GroundTruthResults();
  results.erase(results.begin());  // one instance without an estimate: +∞, counted in n
  const std::string csv = (dir / "gt_fixture-test.csv").string();
  ASSERT_TRUE(posevote::io::WriteBopResults(csv, results).ok());
  const CliRun r = Posevote("eval --dataset " + fixture.root().string() + " --results " + csv + " --no-vsd --out " +
                            (dir / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(dir / "out" / "eval.json");
  const auto doc = nlohmann::json::parse(in);
  const double n = fixture.num_instances();
  EXPECT_NEAR(doc["totals"]["ar_mssd"].get<double>(), (n - 1) / n, 1e-12);
  EXPECT_NEAR(doc["totals"]["add_s_auc_all"].get<double>(), 100 * (n - 1) / n, 1e-9);
  EXPECT_EQ(doc["totals"]["ar_vsd"].get<double>(), 0.0);
  EXPECT_TRUE(doc["instances"][0]["add_s_m"].is_null()) << doc["instances"][0].dump();
}

TEST(Cli, EvalReportsBadInput) {
  posevote::io::testing::TempDir dir;
  const posevote::eval::testing::BopSceneFixture fixture(dir / "dataset");
  const std::string csv = posevote::io::testing::WriteFile(dir / "bad.csv", "scene,im\n1,2\n").string();
  CliRun r = Posevote("eval --dataset " + fixture.root().string() + " --results " + csv);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "bad.csv")) << r.output;
  r = Posevote("eval --dataset " + fixture.root().string() + " --split val --results " + csv);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "val")) << r.output;
  r = Posevote("eval --dataset " + fixture.root().string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "--results")) << r.output;
}

// The README's first command ends in `posevote demo`: the shipped DFTr-tiny on a held-out scene.
// The network runs only in builds with LibTorch (POSEVOTE_WITH_TORCH); `demo --predictor oracle`
// and everything else here run in every build. (Asked at compile time.)
#ifdef POSEVOTE_WITH_TORCH
constexpr bool HasDemoCommand() { return true; }
#else
constexpr bool HasDemoCommand() { return false; }
#endif

TEST(Cli, DemoRunsTheShippedModelWithTheVoterSwap) {
  if (!HasDemoCommand()) GTEST_SKIP() << "posevote was built without LibTorch";
  const auto out = std::filesystem::temp_directory_path() / "posevote_cli_demo";
  std::filesystem::remove_all(out);
  const CliRun r = Posevote("demo --frames 1 --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "predictor/learned, DFTr-tiny")) << r.output;
  EXPECT_TRUE(Contains(r.output, "MeanShift / WVWV voting time")) << r.output;
  EXPECT_TRUE(std::filesystem::exists(out / "frame0_wvwv.png"));
  EXPECT_TRUE(std::filesystem::exists(out / "frame0_meanshift.png"));
  EXPECT_TRUE(std::filesystem::exists(out / "heldout" / "test_targets_bop19.json"));
  std::filesystem::remove_all(out);
}

TEST(Cli, DemoWithOracleFields) {
  const auto out = std::filesystem::temp_directory_path() / "posevote_cli_demo_oracle";
  std::filesystem::remove_all(out);
  const CliRun r = Posevote("demo --predictor oracle --frames 1 --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "predictor/oracle")) << r.output;
  EXPECT_TRUE(Contains(r.output, "re-voting the same fields of the same forward pass")) << r.output;
  EXPECT_TRUE(Contains(r.output, "HIT")) << r.output;
  EXPECT_TRUE(std::filesystem::exists(out / "frame0_meanshift.png"));
  std::filesystem::remove_all(out);
  if (!HasDemoCommand()) {  // a torch-free build says how to run the demo instead of the network
    const CliRun learned = Posevote("demo --frames 1 --out " + out.string());
    EXPECT_EQ(learned.exit_code, 2) << learned.output;
    EXPECT_TRUE(Contains(learned.output, "--predictor oracle")) << learned.output;
  }
}

TEST(Cli, DemoWithMissingWeightsSaysWhatToDo) {
  if (!HasDemoCommand()) GTEST_SKIP() << "posevote was built without LibTorch";
  const CliRun r = Posevote("demo --frames 1 --weights /nonexistent/weights.pt --out " +
                            (std::filesystem::temp_directory_path() / "posevote_cli_demo_missing").string());
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "/nonexistent/weights.pt")) << r.output;
}

// A small synthetic BOP dataset at the DFTr-tiny resolution (written once per test binary).
const std::filesystem::path& RunDataset() {
  static const std::filesystem::path out = [] {
    const auto dir = std::filesystem::temp_directory_path() / "posevote_cli_run_data";
    std::filesystem::remove_all(dir);
    const CliRun r = Posevote("synth --out " + dir.string() + " --scenes 1 --frames 2 --seed 11 --width 160 --height 120");
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return dir;
  }();
  return out;
}

nlohmann::json ReadJson(const std::filesystem::path& path) {
  std::ifstream is(path);
  return nlohmann::json::parse(is);
}

TEST(Cli, RunScoresADatasetSplitAndComparesVoters) {
  const auto data = RunDataset();
  const auto json_path = std::filesystem::temp_directory_path() / "posevote_cli_run.json";
  const auto overlays = std::filesystem::temp_directory_path() / "posevote_cli_run_overlays";
  std::filesystem::remove_all(overlays);
  // Oracle fields without noise: every pose must come back within a few mm of the ground truth.
  const CliRun r = Posevote("run --config " + Config("oracle.yaml") + " --dataset " + data.string() +
                            " --set predictor.params.angular_noise_deg=0 --set predictor.params.outlier_fraction=0" +
                            " --set predictor.params.magnitude_noise=0 --compare-voter voter/meanshift --json " +
                            json_path.string() + " --out " + overlays.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "ADD-S AUC")) << r.output;
  EXPECT_TRUE(Contains(r.output, "voter/meanshift")) << r.output;
  const nlohmann::json j = ReadJson(json_path);
  // The ground truth, read independently from the dataset's files.
  const nlohmann::json gt = ReadJson(data / "test" / "000000" / "scene_gt.json");
  const nlohmann::json info = ReadJson(data / "test" / "000000" / "scene_gt_info.json");
  std::size_t instances = 0;
  for (const auto& [im, list] : gt.items()) instances += list.size();
  // The same report as eval --config (one command): the first voter's figures, then the compared one.
  EXPECT_EQ(j["voter"], "voter/wvwv");
  ASSERT_EQ(j["compare"].size(), 1u);
  EXPECT_EQ(j["compare"][0]["voter"], "voter/meanshift");
  EXPECT_EQ(j["totals"].contains("keypoint_error_mean_m"), true);
  EXPECT_EQ(j["counts"]["instances"].get<std::size_t>(), instances);
  EXPECT_EQ(j["compare"][0]["counts"]["instances"].get<std::size_t>(), instances);
  // Every pose of the first voter's CSV against the ground truth.
  auto results = io::ReadBopResults(overlays / "posevote-oracle_posevoteclirundata-test.csv");
  ASSERT_TRUE(results.ok()) << results.status().message();
  int well_visible = 0, found = 0;
  for (const auto& [im, list] : gt.items()) {
    for (std::size_t g = 0; g < list.size(); ++g) {
      const int obj_id = list[g]["obj_id"];
      const bool visible = info[im][g]["visib_fract"].get<double>() >= 0.3;
      well_visible += visible ? 1 : 0;
      for (const io::BopResult& e : results.value()) {
        if (e.obj_id != obj_id || std::to_string(e.im_id) != im) continue;
        ++found;
        for (int a = 0; a < 3; ++a) {
          EXPECT_NEAR(1e3 * e.cam_from_obj.translation[a], list[g]["cam_t_m2c"][a].get<double>(), 3.0) << im << " " << obj_id;
        }
        for (int k = 0; k < 9; ++k) {
          EXPECT_NEAR(e.cam_from_obj.rotation(k / 3, k % 3), list[g]["cam_R_m2c"][k].get<double>(), 0.05) << im << " " << obj_id;
        }
      }
    }
  }
  EXPECT_GE(found, well_visible);
  EXPECT_GT(j["totals"]["add_s_auc_all"].get<double>(), 50.0);
  EXPECT_TRUE(j["run"]["stage_ms"].contains("preprocess"));
  EXPECT_TRUE(j["run"]["stage_ms"].contains("vote"));
  EXPECT_TRUE(std::filesystem::exists(overlays / "000000_000000_wvwv.png"));
  EXPECT_TRUE(std::filesystem::exists(overlays / "000000_000001_meanshift.png"));
  EXPECT_TRUE(std::filesystem::exists(overlays / "posevote-oracle-meanshift_posevoteclirundata-test.csv"));

  // eval --config on the same split prints the same figures, every one of them.
  const auto eval_out = std::filesystem::temp_directory_path() / "posevote_cli_run_as_eval";
  std::filesystem::remove_all(eval_out);
  const CliRun e = Posevote("eval --config " + Config("oracle.yaml") + " --dataset " + data.string() +
                            " --set predictor.params.angular_noise_deg=0 --set predictor.params.outlier_fraction=0" +
                            " --set predictor.params.magnitude_noise=0 --compare-voter voter/meanshift --no-vsd --out " +
                            eval_out.string());
  ASSERT_EQ(e.exit_code, 0) << e.output;
  const nlohmann::json k = ReadJson(eval_out / "eval.json");
  for (const char* part : {"totals", "objects", "counts", "bop", "curve", "instances"}) {
    EXPECT_EQ(k[part], j[part]) << part;
    EXPECT_EQ(k["compare"][0][part], j["compare"][0][part]) << part;
  }
  // And the tables on the terminal: the lines from the first per-object table on are the same.
  const auto tables = [](const std::string& text) { return text.substr(text.find("eval (voter/wvwv)")); };
  std::string run_text = tables(r.output), eval_text = tables(e.output);
  run_text = run_text.substr(0, run_text.find("wrote "));
  eval_text = eval_text.substr(0, eval_text.find("wrote "));
  std::string vote_free_run, vote_free_eval;  // vote times differ between two runs
  for (const std::string* t : {&run_text, &eval_text}) {
    std::string out;
    for (const std::string& line : util::Split(*t, '\n')) {
      if (line.find("voter/") == 0) continue;
      out += line + "\n";
    }
    (t == &run_text ? vote_free_run : vote_free_eval) = out;
  }
  EXPECT_EQ(vote_free_run, vote_free_eval);
  std::filesystem::remove_all(eval_out);
  std::filesystem::remove(json_path);
  std::filesystem::remove_all(overlays);
}

TEST(Cli, EvalRunsAPipelineOverASplitAndScoresItLikeItsCsv) {
  const auto data = RunDataset();
  const auto out = std::filesystem::temp_directory_path() / "posevote_cli_eval_config";
  std::filesystem::remove_all(out);
  const std::string oracle = " --set predictor.params.angular_noise_deg=0 --set predictor.params.outlier_fraction=0"
                             " --set predictor.params.magnitude_noise=0";
  const CliRun r = Posevote("eval --config " + Config("oracle.yaml") + " --dataset " + data.string() + " --split test" +
                            oracle + " --no-vsd --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "per-stage time (ms): preprocess")) << r.output;
  // The BOP'19 CSV, named as bop_toolkit's scripts parse it (METHOD_DATASET-SPLIT.csv).
  const auto csv = out / "posevote-oracle_posevoteclirundata-test.csv";
  ASSERT_TRUE(std::filesystem::exists(csv)) << r.output;
  auto results = io::ReadBopResults(csv);
  ASSERT_TRUE(results.ok()) << results.status().message();
  // Every estimate against the ground truth, read independently from the dataset's files.
  const nlohmann::json gt = ReadJson(data / "test" / "000000" / "scene_gt.json");
  ASSERT_FALSE(results.value().empty());
  for (const io::BopResult& e : results.value()) {
    EXPECT_EQ(e.scene_id, 0);
    EXPECT_GT(e.time_s, 0.0);
    bool matched = false;
    for (const auto& g : gt[std::to_string(e.im_id)]) {
      if (g["obj_id"].get<int>() != e.obj_id) continue;
      matched = true;
      for (int a = 0; a < 3; ++a) {
        EXPECT_NEAR(1e3 * e.cam_from_obj.translation[a], g["cam_t_m2c"][a].get<double>(), 3.0) << e.im_id << " " << e.obj_id;
      }
    }
    EXPECT_TRUE(matched) << e.im_id << " " << e.obj_id;
  }
  const nlohmann::json j = ReadJson(out / "eval.json");
  for (const char* stage : {"preprocess", "predict", "vote", "solve"}) {
    ASSERT_TRUE(j["run"]["stage_ms"].contains(stage)) << j["run"].dump();
    EXPECT_GE(j["run"]["stage_ms"][stage]["p95"].get<double>(), 0.0);
    EXPECT_EQ(j["run"]["stage_ms"][stage]["frames"].get<int>(), 2);
  }
  EXPECT_EQ(j["run"]["csv"][0]["estimates"].get<std::size_t>(), results.value().size());
  EXPECT_EQ(j["counts"]["images"].get<int>(), 2);
  // Scoring the written CSV with --results gives the same figures: one scoring path.
  const auto rescored = out / "rescored.json";
  const CliRun again = Posevote("eval --results " + csv.string() + " --dataset " + data.string() + " --no-vsd --json " +
                                rescored.string() + " --out " + out.string());
  ASSERT_EQ(again.exit_code, 0) << again.output;
  const nlohmann::json k = ReadJson(rescored);
  EXPECT_EQ(k["totals"]["add_s_auc_all"], j["totals"]["add_s_auc_all"]);
  EXPECT_EQ(k["totals"]["ar"], j["totals"]["ar"]);
  EXPECT_GT(j["totals"]["add_s_auc_all"].get<double>(), 50.0);
  // --max-frames scores only the images that ran.
  const CliRun one = Posevote("eval --config " + Config("oracle.yaml") + " --dataset " + data.string() + oracle +
                              " --max-frames 1 --no-vsd --out " + out.string());
  ASSERT_EQ(one.exit_code, 0) << one.output;
  EXPECT_EQ(ReadJson(out / "eval.json")["counts"]["images"].get<int>(), 1);
  std::filesystem::remove_all(out);
}

TEST(Cli, EvalNeedsExactlyOneSourceOfEstimates) {
  const auto data = RunDataset();
  CliRun r = Posevote("eval --dataset " + data.string() + " --config " + Config("oracle.yaml") + " --results x.csv");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "either --results")) << r.output;
  r = Posevote("eval --dataset " + data.string() + " --results x.csv --set voter.params.top_k=3");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "belong to --config")) << r.output;
  r = Posevote("eval --dataset " + data.string() + " --config " + Config("oracle.yaml") + " --set voter.params.nope=1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "nope")) << r.output;
}

TEST(Cli, RunNamesWhatIsMissingOrInconsistent) {
  const auto data = RunDataset();
  const CliRun none = Posevote("run --config " + Config("oracle.yaml"));
  EXPECT_EQ(none.exit_code, 2) << none.output;
  EXPECT_TRUE(Contains(none.output, "either --rgb, --depth and --camera")) << none.output;
  const std::string rgb = (data / "test" / "000000" / "rgb" / "000000.png").string();
  const std::string depth = (data / "test" / "000000" / "depth" / "000000.png").string();
  const CliRun partial = Posevote("run --config " + Config("oracle.yaml") + " --rgb " + rgb + " --depth " + depth);
  EXPECT_EQ(partial.exit_code, 2) << partial.output;
  EXPECT_TRUE(Contains(partial.output, "all of --rgb, --depth and --camera")) << partial.output;
  // A camera of another size than the images: the camera file and both sizes are named.
  const auto camera = std::filesystem::temp_directory_path() / "posevote_cli_run_camera.json";
  std::ofstream(camera) << R"({"fx": 267, "fy": 267, "cx": 320, "cy": 240, "width": 640, "height": 480, "depth_scale": 0.1})";
  const CliRun size = Posevote("run --config " + Config("oracle.yaml") + " --rgb " + rgb + " --depth " + depth +
                               " --camera " + camera.string() + " --objects " + (data / "models").string());
  EXPECT_EQ(size.exit_code, 1) << size.output;
  EXPECT_TRUE(Contains(size.output, camera.string() + ": width/height: the camera is 640×480, the images are 160×120"))
      << size.output;
  // The RGB image given as depth: not 16-bit.
  const CliRun type = Posevote("run --config " + Config("oracle.yaml") + " --rgb " + rgb + " --depth " + rgb +
                               " --camera " + (data / "camera.json").string());
  EXPECT_EQ(type.exit_code, 1) << type.output;
  EXPECT_TRUE(Contains(type.output, rgb + ": --depth: expected a 16-bit single-channel image")) << type.output;
  std::filesystem::remove(camera);
  // A PNG whose header claims 100000×100000 pixels: refused on its header, naming the file and the
  // camera, never decoded (the IHDR chunk is all there is; decoding would fail much later).
  const auto huge = std::filesystem::temp_directory_path() / "posevote_cli_run_huge.png";
  const unsigned char ihdr[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13, 'I', 'H', 'D', 'R',
                                0, 1, 0x86, 0xa0, 0, 1, 0x86, 0xa0, 8, 2, 0, 0, 0, 0, 0, 0, 0};
  std::ofstream(huge, std::ios::binary).write(reinterpret_cast<const char*>(ihdr), sizeof(ihdr));
  const CliRun big = Posevote("run --config " + Config("oracle.yaml") + " --rgb " + huge.string() + " --depth " +
                              depth + " --camera " + (data / "camera.json").string());
  EXPECT_EQ(big.exit_code, 1) << big.output;
  EXPECT_TRUE(Contains(big.output, "error: --rgb: " + huge.string() + ": PNG header gives 100000×100000 pixels, larger "
                                   "than the camera's 160×120 (" + (data / "camera.json").string() + "); not decoded"))
      << big.output;
  std::filesystem::remove(huge);
}

#ifdef POSEVOTE_WITH_TORCH
// One frame through DFTr-tiny read from its files (cv::imread, camera.json, --depth-scale) gives
// exactly the poses of the same frame read through the BOP dataset reader.
TEST(Cli, RunOnOneFrameMatchesTheDatasetPath) {
  const auto data = RunDataset();
  const auto frame_json = std::filesystem::temp_directory_path() / "posevote_cli_run_frame.json";
  const auto split_json = std::filesystem::temp_directory_path() / "posevote_cli_run_split.json";
  const auto out = std::filesystem::temp_directory_path() / "posevote_cli_run_frame";
  std::filesystem::remove_all(out);
  const std::string scene = (data / "test" / "000000").string();
  const CliRun one = Posevote("run --config " + Config("dftr-tiny.yaml") + " --rgb " + scene + "/rgb/000001.png --depth " +
                              scene + "/depth/000001.png --camera " + (data / "camera.json").string() +
                              " --depth-scale 0.1 --out " + out.string() + " --json " + frame_json.string());
  ASSERT_EQ(one.exit_code, 0) << one.output;
  EXPECT_TRUE(Contains(one.output, "total")) << one.output;
  const auto split_out = std::filesystem::temp_directory_path() / "posevote_cli_run_split";
  std::filesystem::remove_all(split_out);
  const CliRun split = Posevote("run --config " + Config("dftr-tiny.yaml") + " --dataset " + data.string() +
                                " --json " + split_json.string() + " --out " + split_out.string());
  ASSERT_EQ(split.exit_code, 0) << split.output;
  const nlohmann::json a = ReadJson(frame_json);
  auto estimates = io::ReadBopResults(split_out / "posevote-dftrtiny_posevoteclirundata-test.csv");
  ASSERT_TRUE(estimates.ok()) << estimates.status().message();
  std::vector<io::BopResult> image1;
  for (const io::BopResult& e : estimates.value()) {
    if (e.im_id == 1) image1.push_back(e);
  }
  std::size_t ok_poses = 0;
  for (const auto& pose : a["poses"]) ok_poses += pose["ok"].get<bool>() ? 1 : 0;
  ASSERT_EQ(ok_poses, image1.size());
  std::size_t q = 0;
  for (const auto& pose : a["poses"]) {
    if (!pose["ok"].get<bool>()) continue;
    const io::BopResult& e = image1[q++];
    EXPECT_EQ(pose["obj_id"].get<int>(), e.obj_id);
    for (int k = 0; k < 9; ++k) EXPECT_NEAR(pose["cam_R_m2c"][k].get<double>(), e.cam_from_obj.rotation(k / 3, k % 3), 1e-9);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(pose["cam_t_m2c"][k].get<double>(), 1e3 * e.cam_from_obj.translation[k], 1e-6);
  }
  std::filesystem::remove_all(split_out);
  for (const char* stage : {"preprocess", "predict", "vote", "solve", "total"}) {
    EXPECT_TRUE(a["timings_ms"].contains(stage)) << stage;
  }
  const cv::Mat overlay = cv::imread((out / "overlay.png").string());
  // The 160×120 frame upscaled 4× to 640×480 (apps/overlay.h), with the header band above it and
  // the label panel beside it.
  EXPECT_GT(overlay.cols, 640);
  EXPECT_GT(overlay.rows, 480);
  std::filesystem::remove(frame_json);
  std::filesystem::remove(split_json);
  std::filesystem::remove_all(out);
}
#endif

#ifdef POSEVOTE_WITH_TORCH
// `posevote train` argument errors: exit code 2 and a message that names the problem.
TEST(TrainCli, RequiredOptionsAreNamed) {
  const CliRun r = Posevote("train --dataset " + (std::string(POSEVOTE_SOURCE_DIR) + "/tests") + " --out /tmp/x");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "--config is required")) << r.output;
}

TEST(TrainCli, MissingDatasetFolderIsNamed) {
  const CliRun r = Posevote("train --config " + Config("oracle.yaml") + " --dataset /nonexistent/ds --out /tmp/x");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "/nonexistent/ds")) << r.output;
}

TEST(TrainCli, NonLearnedPredictorIsRefused) {
  const CliRun r = Posevote("train --config " + Config("oracle.yaml") + " --dataset " + (std::string(POSEVOTE_SOURCE_DIR) + "/tests") +
                            " --out /tmp/posevote_train_cli_unused");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "predictor.type: train needs predictor/learned, got 'predictor/oracle'")) << r.output;
  EXPECT_FALSE(std::filesystem::exists("/tmp/posevote_train_cli_unused"));
}

TEST(TrainCli, RecalibrateBnNeedsBatches) {
  const std::string weights = std::string(POSEVOTE_SOURCE_DIR) + "/models/dftr-synth-tiny.pt";
  const CliRun r = Posevote("train --config " + Config("dftr-tiny.yaml") + " --dataset " +
                            (std::string(POSEVOTE_SOURCE_DIR) + "/tests") + " --out /tmp/x --recalibrate-bn " + weights);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "train.bn_recalibration_batches")) << r.output;
  const CliRun both = Posevote("train --config " + Config("dftr-tiny.yaml") + " --dataset " +
                               (std::string(POSEVOTE_SOURCE_DIR) + "/tests") + " --out /tmp/x --resume --recalibrate-bn " +
                               weights + " --set train.bn_recalibration_batches=10");
  EXPECT_EQ(both.exit_code, 2) << both.output;
  EXPECT_TRUE(Contains(both.output, "--recalibrate-bn")) << both.output;
}

TEST(TrainCli, BadEpochsAndTrainKeysAreUsageErrors) {
  const CliRun r = Posevote("train --config " + Config("oracle.yaml") + " --dataset " + (std::string(POSEVOTE_SOURCE_DIR) + "/tests") +
                            " --out /tmp/x --epochs 0");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(Contains(r.output, "--epochs")) << r.output;
  const CliRun k = Posevote("train --config " + Config("oracle.yaml") + " --dataset " + (std::string(POSEVOTE_SOURCE_DIR) + "/tests") +
                            " --out /tmp/x --set train.batchsize=3");
  EXPECT_EQ(k.exit_code, 2) << k.output;
  EXPECT_TRUE(Contains(k.output, "batch_size")) << k.output;  // the did-you-mean hint
}
#endif

TEST(Cli, UnknownCommandIsAUsageError) {
  const CliRun r = Posevote("frobnicate");
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

}  // namespace

namespace {

std::string TorchFixture(const std::string& name) {
  return std::string(POSEVOTE_SOURCE_DIR) + "/tests/torch_file/data/" + name;
}

TEST(Cli, WeightsInspectListsWhatACheckpointHolds) {
  const CliRun r = Posevote("weights inspect " + TorchFixture("train_checkpoint.pth"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "torch.save zip format, pickle protocol 2")) << r.output;
  EXPECT_TRUE(Contains(r.output, "state_dict: 'model_state', 30 tensors")) << r.output;
  EXPECT_TRUE(Contains(r.output, "'ds_fuse_r2p_pre_layers.0.normlayer.bn.running_var': tensor float32 [6]")) << r.output;
  EXPECT_TRUE(Contains(r.output, "'epoch': int 3")) << r.output;
  EXPECT_TRUE(Contains(r.output, "'lr': float 0.01")) << r.output;
  EXPECT_TRUE(Contains(r.output, "'loss_scale': float 1.0")) << r.output;
  const CliRun cut = Posevote("weights inspect --max-items 3 " + TorchFixture("train_checkpoint.pth"));
  EXPECT_TRUE(Contains(cut.output, "… 15 more (--max-items 0 shows all)")) << cut.output;  // the optimizer state
  EXPECT_TRUE(Contains(cut.output, "'rgbd_seg_layer.1.bias'")) << cut.output;  // the state_dict is never cut

  const CliRun legacy = Posevote("weights inspect " + TorchFixture("values_legacy.pth"));
  ASSERT_EQ(legacy.exit_code, 0) << legacy.output;
  EXPECT_TRUE(Contains(legacy.output, "legacy format")) << legacy.output;
  EXPECT_TRUE(Contains(legacy.output, "'namespace': object argparse.Namespace")) << legacy.output;

  const CliRun bad = Posevote("weights inspect " + Config("oracle.yaml"));
  EXPECT_EQ(bad.exit_code, 1) << bad.output;
  EXPECT_TRUE(Contains(bad.output, "oracle.yaml: not a file torch.save wrote")) << bad.output;
}

TEST(Cli, WeightsImportRefusesAnIncompleteStrictImport) {
  if (!HasDemoCommand()) GTEST_SKIP() << "posevote was built without LibTorch";
  const auto out = std::filesystem::temp_directory_path() / "posevote_cli_weights_import.pt";
  std::filesystem::remove(out);
  const CliRun r = Posevote("weights import --config " + Config("dftr-tiny.yaml") + " --reference " +
                            TorchFixture("train_checkpoint.pth") + " --out " + out.string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "does not match this network")) << r.output;
  EXPECT_TRUE(Contains(r.output, "missing (no reference tensor)")) << r.output;
  EXPECT_FALSE(std::filesystem::exists(out));

  const CliRun partial = Posevote("weights import --allow-partial --config " + Config("dftr-tiny.yaml") +
                                  " --reference " + TorchFixture("train_checkpoint.pth") + " --out " + out.string());
  EXPECT_EQ(partial.exit_code, 0) << partial.output;
  EXPECT_TRUE(Contains(partial.output, "partial import")) << partial.output;
  EXPECT_TRUE(Contains(partial.output, "also in the checkpoint (not needed): epoch: int 3")) << partial.output;
  EXPECT_TRUE(std::filesystem::exists(out));
  std::filesystem::remove(out);

  const CliRun usage = Posevote("weights import --config " + Config("oracle.yaml") + " --reference " +
                                TorchFixture("state_dict.pth") + " --out " + out.string());
  EXPECT_EQ(usage.exit_code, 2) << usage.output;
}

}  // namespace

namespace {

// One failure policy: a refused frame is a counted, reported miss; every frame refused is a
// failure (exit 1); --fail-fast stops at the first.
TEST(Cli, RefusedFramesAreCountedMissesAndAllRefusedIsAFailure) {
  const auto data = std::filesystem::temp_directory_path() / "posevote_cli_refused_data";
  std::filesystem::remove_all(data);
  std::filesystem::copy(RunDataset(), data, std::filesystem::copy_options::recursive);
  const auto depth_dir = data / "test" / "000000" / "depth";
  std::vector<std::filesystem::path> depths;
  for (const auto& e : std::filesystem::directory_iterator(depth_dir)) depths.push_back(e.path());
  std::sort(depths.begin(), depths.end());
  ASSERT_EQ(depths.size(), 2u);
  const auto blank = [&](const std::filesystem::path& p) {
    const cv::Mat d = cv::imread(p.string(), cv::IMREAD_ANYDEPTH);
    ASSERT_FALSE(d.empty());
    ASSERT_TRUE(cv::imwrite(p.string(), cv::Mat::zeros(d.size(), d.type())));
  };
  const auto out = std::filesystem::temp_directory_path() / "posevote_cli_refused_out";
  const std::string eval = "eval --config " + Config("oracle.yaml") + " --dataset " + data.string() + " --no-vsd --out " + out.string();

  blank(depths[0]);  // one of two frames has no depth: refused, its objects are misses
  const CliRun one = Posevote(eval);
  ASSERT_EQ(one.exit_code, 0) << one.output;
  EXPECT_TRUE(Contains(one.output, "1 of 2 frames refused by the pipeline")) << one.output;
  const nlohmann::json j = ReadJson(out / "eval.json");
  EXPECT_EQ(j["run"]["refused_frames"].get<int>(), 1);
  EXPECT_LT(j["totals"]["add_or_adds_accuracy_01d"].get<double>(), 0.75);  // the refused frame's objects missed

  const CliRun fast = Posevote(eval + " --fail-fast");
  EXPECT_EQ(fast.exit_code, 1) << fast.output;
  EXPECT_TRUE(Contains(fast.output, "frame 000000/000000")) << fast.output;

  blank(depths[1]);  // every frame refused
  const CliRun all = Posevote(eval);
  EXPECT_EQ(all.exit_code, 1) << all.output;
  EXPECT_TRUE(Contains(all.output, "refused every frame")) << all.output;
  std::filesystem::remove_all(data);
  std::filesystem::remove_all(out);
}

}  // namespace

namespace {

// `posevote keypoints` writes the object id of the model's file name, or --obj-id's.
TEST(Cli, KeypointsWriteTheObjectIdOfTheFileNameOrOfObjId) {
  const auto dir = std::filesystem::temp_directory_path() / "posevote_cli_keypoints";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const auto source = RunDataset() / "models" / "obj_000001.ply";
  ASSERT_TRUE(std::filesystem::exists(source));
  std::filesystem::copy_file(source, dir / "obj_000007.ply");
  std::filesystem::copy_file(source, dir / "bunny.ply");
  const auto obj_id = [&](const std::filesystem::path& json) { return ReadJson(json)["obj_id"].get<int>(); };

  const CliRun named = Posevote("keypoints " + (dir / "obj_000007.ply").string());
  ASSERT_EQ(named.exit_code, 0) << named.output;
  EXPECT_EQ(obj_id(dir / "obj_000007_keypoints.json"), 7);

  const CliRun given = Posevote("keypoints " + (dir / "bunny.ply").string() + " --obj-id 9");
  ASSERT_EQ(given.exit_code, 0) << given.output;
  EXPECT_EQ(obj_id(dir / "bunny_keypoints.json"), 9);

  const CliRun unknown = Posevote("keypoints " + (dir / "bunny.ply").string());
  ASSERT_EQ(unknown.exit_code, 0) << unknown.output;
  EXPECT_TRUE(Contains(unknown.output, "pass --obj-id N")) << unknown.output;
  EXPECT_EQ(obj_id(dir / "bunny_keypoints.json"), 0);
  std::filesystem::remove_all(dir);
}

}  // namespace

namespace {

// One exit-code rule for every command (docs/reliability.md, "Exit codes"): 1 when the data or
// the work failed (a file that exists but is bad: images, camera.json, scene files, results,
// PLY, checkpoints; an incomplete dataset; a busy output folder), 2 for usage or config (options,
// a path of the command line that does not exist, a config that does not load or compose, an
// output folder that needs --overwrite). One row per command and category.
TEST(Cli, ExitCodesFollowOneRule) {
  namespace fs = std::filesystem;
  posevote::io::testing::TempDir dir;
  const auto copy = [&](const std::string& name) {
    fs::copy(RunDataset(), dir / name, fs::copy_options::recursive);
    return dir / name;
  };
  const fs::path bad_camera = copy("bad_camera"), bad_scene = copy("bad_scene"), bad_depth = copy("bad_depth");
  posevote::io::testing::WriteFile(bad_camera / "camera.json", "{\"fx\": ");
  posevote::io::testing::WriteFile(bad_scene / "test" / "000000" / "scene_gt.json", "[1, 2");
  const fs::path depth = bad_depth / "test" / "000000" / "depth" / "000000.png";
  posevote::io::testing::WriteFile(depth, "not a png");
  const std::string good = RunDataset().string();
  const std::string rgb = (RunDataset() / "test" / "000000" / "rgb" / "000000.png").string();
  const std::string camera = (RunDataset() / "camera.json").string();
  const std::string results = posevote::io::testing::WriteFile(dir / "r.csv", "scene_id,im_id,obj_id,score,R,t,time\n").string();
  const std::string bad_results = posevote::io::testing::WriteFile(dir / "bad.csv", "scene,im\n1,2\n").string();
  const std::string bad_ply = posevote::io::testing::WriteFile(dir / "models" / "obj_000001.ply", "ply\nformat nope\n").string();
  const std::string bad_pt = posevote::io::testing::WriteFile(dir / "bad.pt", "not a checkpoint").string();
  const std::string oracle = Config("oracle.yaml");
  const std::string run_one = "run --config " + oracle + " --rgb " + rgb + " --camera " + camera + " --objects " +
                              (RunDataset() / "models").string() + " --depth ";
  struct Case {
    std::string args;
    int code;
    std::string part;  // a part of the message
  };
  const std::vector<Case> cases = {
      // usage or config: 2
      {"nosuchcommand", 2, "A subcommand is required"},
      {"check-config " + Data("bad_keys.yaml"), 2, "preprocess.sed"},
      {"doctor --matmul-size 1", 2, "--matmul-size"},
      {"synth --out " + (dir / "s").string() + " --scenes 0", 2, "--scenes"},
      {"synth --out " + good, 2, "the output folder is not empty"},
      {"synth --out " + (dir / "s").string() + " --models /nonexistent/models", 2, "/nonexistent/models"},
      {"keypoints /nonexistent/obj_000001.ply", 2, "/nonexistent/obj_000001.ply"},
      {"eval --dataset /nonexistent/ds --results " + results, 2, "/nonexistent/ds"},
      {"eval --dataset " + good + " --results /nonexistent/r.csv", 2, "/nonexistent/r.csv"},
      {"eval --dataset " + good + " --config " + Data("bad_keys.yaml"), 2, "preprocess.sed"},
      {"run --config " + oracle + " --rgb /nonexistent/rgb.png --depth " + rgb + " --camera " + camera, 2,
       "/nonexistent/rgb.png"},
      {"run --config " + Data("bad_keys.yaml") + " --dataset " + good, 2, "preprocess.sed"},
      {"run --config " + oracle + " --dataset /nonexistent/ds", 2, "/nonexistent/ds"},
      {"weights inspect /nonexistent/w.pt", 2, "/nonexistent/w.pt"},
      // the data or the work failed: 1
      {"synth --out " + (dir / "s2").string() + " --models " + (dir / "models").string() +
           " --scenes 1 --frames 1 --width 32 --height 32",
       1, bad_ply},
      {"keypoints " + bad_ply, 1, bad_ply},
      {"eval --dataset " + good + " --results " + bad_results, 1, bad_results},
      {"eval --dataset " + bad_camera.string() + " --results " + results, 1, (bad_camera / "camera.json").string()},
      {"eval --dataset " + bad_scene.string() + " --results " + results, 1,
       (bad_scene / "test" / "000000" / "scene_gt.json").string()},
      {"eval --dataset " + bad_scene.string() + " --config " + oracle + " --no-vsd --out " + (dir / "o1").string(), 1,
       "scene_gt.json"},
      {"eval --dataset " + bad_depth.string() + " --config " + oracle + " --no-vsd --fail-fast --out " +
           (dir / "o2").string(),
       1, depth.string()},
      {"run --config " + oracle + " --dataset " + bad_camera.string() + " --out " + (dir / "o3").string(), 1,
       "camera.json"},
      {"run --config " + oracle + " --dataset " + bad_scene.string() + " --out " + (dir / "o4").string(), 1,
       "scene_gt.json"},
      {run_one + depth.string(), 1, depth.string()},
      {"run --config " + oracle + " --rgb " + rgb + " --depth " + (RunDataset() / "test/000000/depth/000000.png").string() +
           " --camera " + (bad_camera / "camera.json").string(),
       1, (bad_camera / "camera.json").string()},
      {"weights inspect " + bad_pt, 1, bad_pt},
  };
  for (const Case& c : cases) {
    const CliRun r = Posevote(c.args);
    EXPECT_EQ(r.exit_code, c.code) << c.args << "\n" << r.output;
    EXPECT_TRUE(Contains(r.output, c.part)) << c.args << "\n" << r.output;
  }
}

}  // namespace
