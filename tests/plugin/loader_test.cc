// Loader tests through a real dlopen of real libraries: the good fixture (libposevote_alpha.so)
// and one deliberately broken library per failure mode (see fixtures/ and CMakeLists.txt).
#include "posevote/plugin/loader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <ostream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "posevote/pipeline/interfaces.h"
#include "posevote/plugin/abi.h"
#include "posevote/util/strings.h"

namespace posevote::plugin {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::StartsWith;
using util::StatusCode;

const std::string kAlpha = POSEVOTE_FIXTURE_ALPHA;
const std::string kTwin = POSEVOTE_FIXTURE_TWIN;

// "plugin library '<path>': " — the start of every message about one library.
std::string Prefix(const std::string& path) { return "plugin library '" + path + "': "; }

// A fresh folder per test, removed afterwards.
class TempFolder {
 public:
  TempFolder() {
    const auto* test = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() /
            ("posevote_plugin_test_" + std::to_string(getpid()) + "_" + test->test_suite_name() + "_" + test->name());
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempFolder() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  TempFolder(const TempFolder&) = delete;
  TempFolder& operator=(const TempFolder&) = delete;

  // Creates folder/name as a symlink to `target` and returns its path.
  std::string Link(const std::string& relative, const std::string& target) const {
    const fs::path link = path_ / relative;
    fs::create_directories(link.parent_path());
    fs::create_symlink(target, link);
    return link.string();
  }
  std::string Sub(const std::string& relative) const { return (path_ / relative).string(); }
  std::string path() const { return path_.string(); }

 private:
  fs::path path_;
};

// The votes of one object whose field 0 keypoint is `keypoint`: point i votes for
// keypoint + noise_i, where the noises sum to zero (mean exact) and the middle one is zero
// (median exact); `outlier` is added to the first point's vote, whose noise is positive, so
// for a positive outlier the median vote stays the zero-noise one.
pipeline::VoteInput VotesFor(const Eigen::Vector3f& keypoint, const Eigen::Vector3f& outlier) {
  pipeline::VoteInput input;
  input.obj_id = 1;
  input.points.resize(3, 3);
  input.points << 0.5f, 0.25f, 1.0f,  //
      -0.25f, 0.75f, 1.5f,            //
      0.0f, -0.5f, 2.0f;
  Points3f noise(3, 3);
  noise << 0.125f, -0.0625f, 0.25f,  //
      0.0f, 0.0f, 0.0f,              //
      -0.125f, 0.0625f, -0.25f;
  noise.row(0) += outlier.transpose();
  Points3f votes = noise.rowwise() + keypoint.transpose();
  input.offsets.push_back(input.points - votes);
  return input;
}

TEST(LoaderTest, GoodLibraryRegistersEntriesStampedWithItsPath) {
  Registry registry;
  Loader loader;
  ASSERT_TRUE(loader.LoadLibrary(kAlpha, registry).ok());
  EXPECT_THAT(registry.Keys(), ElementsAre("voter/mean", "voter/median"));
  for (const PluginInfo* info : registry.List()) {
    EXPECT_EQ(info->library, kAlpha) << info->key;
    EXPECT_NE(info->schema->Find("min_points"), nullptr) << info->key;
  }
  ASSERT_EQ(loader.libraries().size(), 1u);
  const LoadedLibrary& loaded = loader.libraries()[0];
  EXPECT_EQ(loaded.path, kAlpha);
  EXPECT_EQ(loaded.real_path, fs::canonical(kAlpha).string());
  EXPECT_EQ(loaded.family, "alpha");
  EXPECT_THAT(loaded.keys, ElementsAre("voter/mean", "voter/median"));
  EXPECT_EQ(loaded.registry, &registry);
}

TEST(LoaderTest, VotersFromALoadedLibraryWorkThroughTheCoreInterface) {
  Registry registry;
  Loader loader;
  ASSERT_TRUE(loader.LoadLibrary(kAlpha, registry).ok());
  // Create<Voter> dynamic_casts the library's object to the core's Voter: this only works when
  // the interface's typeinfo lives in libposevote_core alone (RTLD_LOCAL, hidden visibility).
  auto mean = registry.Create<pipeline::Voter>("voter/mean", config::ConfigNode::Map());
  ASSERT_TRUE(mean.ok()) << mean.status().ToString();
  EXPECT_EQ((*mean)->key(), "voter/mean");
  auto median = registry.Create<pipeline::Voter>("voter/median", config::ConfigNode::Map());
  ASSERT_TRUE(median.ok()) << median.status().ToString();

  const Eigen::Vector3f keypoint(0.125f, -0.375f, 0.75f);
  auto clean = (*mean)->Vote(VotesFor(keypoint, Eigen::Vector3f::Zero()));
  ASSERT_TRUE(clean.ok()) << clean.status().ToString();
  ASSERT_EQ(clean->positions.rows(), 1);
  // Inputs are dyadic fractions, so every step is exact in float.
  EXPECT_EQ(clean->positions.row(0), keypoint.cast<double>().transpose());
  EXPECT_THAT(clean->inlier_counts, ElementsAre(3));

  // One vote off by 0.75 m on x: the mean moves by 0.25 m, the median does not move.
  const Eigen::Vector3f outlier(0.75f, 0.0f, 0.0f);
  auto mean_votes = (*mean)->Vote(VotesFor(keypoint, outlier));
  auto median_votes = (*median)->Vote(VotesFor(keypoint, outlier));
  ASSERT_TRUE(mean_votes.ok() && median_votes.ok());
  EXPECT_EQ(mean_votes->positions(0, 0), 0.375);
  EXPECT_EQ(median_votes->positions.row(0), keypoint.cast<double>().transpose());
}

TEST(LoaderTest, ParamsReachTheLibrarysPlugin) {
  Registry registry;
  Loader loader;
  ASSERT_TRUE(loader.LoadLibrary(kAlpha, registry).ok());
  config::ConfigNode params = config::ConfigNode::Map();
  params.Set("min_points", config::ConfigNode::Scalar("5"));
  auto voter = registry.Create<pipeline::Voter>("voter/mean", params);
  ASSERT_TRUE(voter.ok()) << voter.status().ToString();
  auto votes = (*voter)->Vote(VotesFor(Eigen::Vector3f::Zero(), Eigen::Vector3f::Zero()));
  ASSERT_FALSE(votes.ok());
  EXPECT_EQ(votes.status().code(), StatusCode::kDegenerate);
  EXPECT_EQ(votes.status().message(), "voter/mean: 3 points, need at least 5");
}

TEST(LoaderTest, CreateChecksTheKindOfALoadedPlugin) {
  Registry registry;
  Loader loader;
  ASSERT_TRUE(loader.LoadLibrary(kAlpha, registry).ok());
  auto solver = registry.Create<pipeline::PoseSolver>("voter/mean", config::ConfigNode::Map());
  ASSERT_FALSE(solver.ok());
  EXPECT_EQ(solver.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(solver.status().message(), "plugin 'voter/mean' is not of kind 'solver'");
}

// The dynamic symbol table as `nm -D --defined-only` lists it: one name per defined symbol.
std::set<std::string> DefinedDynamicSymbols(const std::string& library) {
  const std::string command = std::string(POSEVOTE_NM) + " -D --defined-only '" + library + "' 2>&1";
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(command.c_str(), "r"), &pclose);
  EXPECT_NE(pipe, nullptr) << command;
  std::set<std::string> names;
  if (pipe == nullptr) return names;
  char line[4096];
  while (std::fgets(line, sizeof(line), pipe.get()) != nullptr) {
    std::istringstream fields(line);
    std::string field, last;
    while (fields >> field) last = field;  // "ADDRESS TYPE NAME": the name is the last field
    if (!last.empty()) names.insert(last);
  }
  return names;
}

TEST(LoaderTest, GoodLibraryExportsExactlyTheTwoEntrySymbols) {
  EXPECT_THAT(DefinedDynamicSymbols(kAlpha), ElementsAre("posevote_plugin_abi", "posevote_plugin_register"));
}

TEST(LoaderTest, LoadingTheSameFileTwiceIsANoOp) {
  TempFolder folder;
  const std::string alias = folder.Link("libposevote_alias.so", kAlpha);
  Registry registry;
  Loader loader;
  ASSERT_TRUE(loader.LoadLibrary(kAlpha, registry).ok());
  const util::Status again = loader.LoadLibrary(kAlpha, registry);
  EXPECT_TRUE(again.ok()) << again.ToString();
  const util::Status via_symlink = loader.LoadLibrary(alias, registry);  // same real path
  EXPECT_TRUE(via_symlink.ok()) << via_symlink.ToString();
  EXPECT_EQ(loader.libraries().size(), 1u);
  EXPECT_EQ(registry.size(), 2u);
  EXPECT_EQ(registry.Find("voter/mean")->library, kAlpha);
}

TEST(LoaderTest, SameFileCanFillASecondRegistry) {
  Registry first, second;
  Loader loader;
  ASSERT_TRUE(loader.LoadLibrary(kAlpha, first).ok());
  ASSERT_TRUE(loader.LoadLibrary(kAlpha, second).ok());
  EXPECT_THAT(second.Keys(), ElementsAre("voter/mean", "voter/median"));
  EXPECT_EQ(loader.libraries().size(), 2u);
}

// One broken library per failure mode: loading it into an empty registry fails with `code`
// and exactly the message "plugin library '<path>': <cause>", and adds nothing.
struct FailureCase {
  std::string name;
  std::string path;
  StatusCode code;
  std::string cause;
};

void PrintTo(const FailureCase& failure, std::ostream* os) { *os << failure.name; }

class LoaderFailureTest : public ::testing::TestWithParam<FailureCase> {};

TEST_P(LoaderFailureTest, FailsNamingTheFileAndTheCauseAndAddsNothing) {
  const FailureCase& failure = GetParam();
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadLibrary(failure.path, registry);
  EXPECT_EQ(status.code(), failure.code) << status.ToString();
  EXPECT_EQ(status.message(), Prefix(failure.path) + failure.cause);
  EXPECT_EQ(registry.size(), 0u);
  EXPECT_TRUE(loader.libraries().empty());
}

INSTANTIATE_TEST_SUITE_P(
    Modes, LoaderFailureTest,
    ::testing::Values(
        FailureCase{"MissingFile", std::string(POSEVOTE_FIXTURE_DIR) + "/libposevote_missing.so", StatusCode::kNotFound,
                    "file not found"},
        FailureCase{"NoEntrySymbols", POSEVOTE_FIXTURE_EMPTY, StatusCode::kNotFound,
                    "not a posevote plugin library: it does not export posevote_plugin_abi and "
                    "posevote_plugin_register (define both with POSEVOTE_PLUGIN_LIBRARY)"},
        FailureCase{"OnlyTheAbiRecord", POSEVOTE_FIXTURE_HALF, StatusCode::kNotFound,
                    "not a posevote plugin library: it does not export posevote_plugin_register "
                    "(define both with POSEVOTE_PLUGIN_LIBRARY)"},
        // Its dependency defines both entry points; only the library's own symbols count.
        FailureCase{"EntryPointsOnlyInADependency", POSEVOTE_FIXTURE_BORROWER, StatusCode::kNotFound,
                    "not a posevote plugin library: it does not export posevote_plugin_abi and "
                    "posevote_plugin_register (define both with POSEVOTE_PLUGIN_LIBRARY)"},
        // The register function would succeed: the record is refused before it is called.
        FailureCase{"AbiVersionMismatch", POSEVOTE_FIXTURE_FUTURE, StatusCode::kAbiMismatch,
                    "ABI mismatch: abi_version 999 (library) vs " + std::to_string(POSEVOTE_PLUGIN_ABI_VERSION) +
                        " (framework); rebuild it against this posevote"},
        // The library registers voter/partial before failing: the staging registry keeps it out.
        FailureCase{"RegisterReportsFailure", POSEVOTE_FIXTURE_FAILING, StatusCode::kInternal,
                    "register function failed: calibration table 'alpha.bin' is missing"},
        FailureCase{"RegisterThrowsAndTheLibraryCatchesIt", POSEVOTE_FIXTURE_THROWING, StatusCode::kInternal,
                    "register function failed: exception: boom in RegisterThrowing"},
        FailureCase{"ExceptionEscapesAHandWrittenEntryPoint", POSEVOTE_FIXTURE_RAWTHROW, StatusCode::kInternal,
                    "register function let an exception escape: escaped from posevote_plugin_register"}),
    [](const ::testing::TestParamInfo<FailureCase>& param_info) { return param_info.param.name; });

// The borrower fixture is refused only because its entry points belong to this dependency,
// which is itself a good library.
TEST(LoaderTest, TheBorrowersDependencyIsAGoodLibrary) {
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadLibrary(POSEVOTE_FIXTURE_PROVIDER, registry);
  ASSERT_TRUE(status.ok()) << status.ToString();
  EXPECT_THAT(registry.Keys(), ElementsAre("voter/provided"));
}

TEST(LoaderTest, TextFileIsNotASharedLibrary) {
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadLibrary(POSEVOTE_FIXTURE_BOGUS, registry);
  EXPECT_EQ(status.code(), StatusCode::kParseError);
  EXPECT_THAT(status.message(), StartsWith(Prefix(POSEVOTE_FIXTURE_BOGUS) + "not a loadable shared library: "));
  EXPECT_THAT(status.message(), HasSubstr("invalid ELF header"));  // dlopen's own words
  EXPECT_EQ(registry.size(), 0u);
}

TEST(LoaderTest, DuplicateKeyAcrossLibrariesLeavesTheRegistryUnchanged) {
  Registry registry;
  Loader loader;
  ASSERT_TRUE(loader.LoadLibrary(kAlpha, registry).ok());
  const util::Status status = loader.LoadLibrary(kTwin, registry);
  EXPECT_EQ(status.code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(status.message(),
            Prefix(kTwin) + "plugin 'voter/mean' from " + kTwin + " is already registered by " + kAlpha);
  EXPECT_THAT(registry.Keys(), ElementsAre("voter/mean", "voter/median"));  // no voter/twin_only
  EXPECT_EQ(registry.Find("voter/mean")->library, kAlpha);
  EXPECT_EQ(loader.libraries().size(), 1u);
}

TEST(LoaderTest, UnknownKeyListsKnownKeysOfThatKindAndTheClosestMatch) {
  Registry registry;
  Loader loader;
  ASSERT_TRUE(loader.LoadLibrary(kAlpha, registry).ok());
  const std::string expected =
      "unknown plugin 'voter/meen' (did you mean 'voter/mean'?); known voter plugins: voter/mean, voter/median";
  const util::Status unknown = registry.UnknownKey("voter/meen");
  EXPECT_EQ(unknown.code(), StatusCode::kNotFound);
  EXPECT_EQ(unknown.message(), expected);
  auto created = registry.Create<pipeline::Voter>("voter/meen", config::ConfigNode::Map());
  ASSERT_FALSE(created.ok());
  EXPECT_EQ(created.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(created.status().message(), expected);
  EXPECT_EQ(registry.UnknownKey("solver/kabsch").message(),
            "unknown plugin 'solver/kabsch'; no plugins of kind 'solver' are loaded");
}

// LoadFolders describes libraries by their manifests: the broken fixtures have none (writing one
// would open them) and are refused as such, unopened; twin's manifest duplicates alpha's key.
TEST(LoadFoldersTest, LoadsTheGoodLibrariesAndReportsEachBadOne) {
  const std::string dir = POSEVOTE_FIXTURE_DIR;
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadFolders({dir}, registry);
  // Files are described in name order; the first failure (the text file) gives the code.
  EXPECT_EQ(status.code(), StatusCode::kNotFound);
  const std::vector<std::string> lines = util::Split(status.message(), '\n');
  const std::vector<std::string> bad = {"bogus", "borrower", "empty",    "failing", "future",
                                        "half",  "rawthrow", "throwing", "twin"};
  ASSERT_EQ(lines.size(), bad.size()) << status.message();
  for (std::size_t i = 0; i < bad.size(); ++i) {
    const std::string library = dir + "/libposevote_" + bad[i] + ".so";
    EXPECT_THAT(lines[i], StartsWith(Prefix(library))) << i;
    if (i + 1 < bad.size()) {
      EXPECT_THAT(lines[i], HasSubstr("no manifest '" + dir + "/libposevote_" + bad[i] + ".manifest.yaml' beside it"));
    }
  }
  EXPECT_THAT(lines.back(),
              HasSubstr("plugin 'voter/mean' from " + dir + "/libposevote_twin.so is already registered by " + dir +
                        "/libposevote_alpha.so"));
  EXPECT_THAT(registry.Keys(), ElementsAre("voter/mean", "voter/median"));
  ASSERT_EQ(loader.libraries().size(), 1u);
  EXPECT_EQ(loader.libraries()[0].path, dir + "/libposevote_alpha.so");
}

TEST(LoadFoldersTest, AFileNameLoadedFromAnEarlierFolderHidesLaterOnes) {
  TempFolder folder;
  const std::string first = folder.Sub("first");
  const std::string second = folder.Sub("second");
  folder.Link("first/libposevote_alpha.so", kAlpha);
  folder.Link("first/libposevote_alpha.manifest.yaml", ManifestPathFor(kAlpha));
  // Loading this one would fail (twin duplicates voter/mean): it must not be tried.
  folder.Link("second/libposevote_alpha.so", kTwin);
  folder.Link("second/not_a_plugin.so", POSEVOTE_FIXTURE_BOGUS);  // wrong name: ignored
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadFolders({folder.Sub("missing"), first, second}, registry);
  EXPECT_TRUE(status.ok()) << status.ToString();
  ASSERT_EQ(loader.libraries().size(), 1u);
  EXPECT_EQ(loader.libraries()[0].path, first + "/libposevote_alpha.so");
  EXPECT_EQ(registry.Find("voter/mean")->library, first + "/libposevote_alpha.so");
  EXPECT_EQ(registry.Find("voter/twin_only"), nullptr);
}

TEST(LoadFoldersTest, AFileNameThatFailedInAnEarlierFolderIsTriedAgain) {
  TempFolder folder;
  const std::string stale = folder.Link("stale/libposevote_alpha.so", POSEVOTE_FIXTURE_FUTURE);
  {
    // The manifest of a library built against a future posevote.
    std::ifstream in(ManifestPathFor(kAlpha));
    std::stringstream text;
    text << in.rdbuf();
    std::string manifest = text.str();
    manifest.replace(manifest.find("abi_version: 3"), 14, "abi_version: 999");
    std::ofstream(folder.Sub("stale/libposevote_alpha.manifest.yaml")) << manifest;
  }
  const std::string good = folder.Link("good/libposevote_alpha.so", kAlpha);
  folder.Link("good/libposevote_alpha.manifest.yaml", ManifestPathFor(kAlpha));
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadFolders({folder.Sub("stale"), folder.Sub("good")}, registry);
  EXPECT_EQ(status.code(), StatusCode::kAbiMismatch);
  EXPECT_THAT(status.message(), StartsWith(Prefix(stale) + "ABI mismatch (manifest '" + folder.Sub("stale") +
                                           "/libposevote_alpha.manifest.yaml'): abi_version 999"));
  EXPECT_EQ(util::Split(status.message(), '\n').size(), 1u);
  EXPECT_EQ(registry.Find("voter/mean")->library, good);
}

TEST(LoadFoldersTest, MissingFoldersAreSkippedSilently) {
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadFolders({"/nonexistent/posevote/plugins", ""}, registry);
  EXPECT_TRUE(status.ok()) << status.ToString();
  EXPECT_EQ(registry.size(), 0u);
}

// The real plugin libraries of this build (whatever families the tree has) all load, and each
// of their entries names its library.
TEST(LoadFoldersTest, BuildTreePluginLibrariesLoad) {
  const std::string dir = POSEVOTE_BUILD_PLUGIN_DIR;
  std::error_code error;
  if (!fs::is_directory(dir, error) || fs::is_empty(dir, error)) GTEST_SKIP() << "no plugin libraries in " << dir;
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadFolders({dir}, registry);
  ASSERT_TRUE(status.ok()) << status.ToString();
  for (const LoadedLibrary& library : loader.libraries()) {
    EXPECT_THAT(library.path, StartsWith(dir + "/libposevote_" + library.family + ".so"));
    for (const std::string& key : library.keys) EXPECT_EQ(registry.Find(key)->library, library.path) << key;
  }
}

// The worked example of docs/plugins.md (examples/plugins/voter_mine.cc), described from its
// manifest and opened at the first Create as any plugin on the search path. Votes around a known
// keypoint: six at ±1/64 m on each axis, one on it, one at (1, 1, 1)/64 m and two outliers 0.5 m
// away (dyadic values, exact in float). The coordinate-wise median is the keypoint; the flat
// kernel then averages exactly the eight near votes, the Gaussian one weighs them and the
// outliers (by exp(-78)); both means are checked against the definition evaluated here.
TEST(ExamplePluginTest, VoterMineFromTheDocsLoadsAndVotes) {
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadFolders({POSEVOTE_EXAMPLE_PLUGIN_DIR}, registry);
  ASSERT_TRUE(status.ok()) << status.ToString();
  ASSERT_THAT(registry.Keys(), ElementsAre("voter/mine"));

  const Eigen::Vector3d keypoint(0.125, -0.25, 0.75);
  const double d = 1.0 / 64;
  std::vector<Eigen::Vector3d> votes = {{0, 0, 0}, {d, 0, 0},  {-d, 0, 0},  {0, d, 0},   {0, -d, 0},
                                        {0, 0, d}, {0, 0, -d}, {0.5, 0, 0}, {0, 0.5, 0}, {d, d, d}};
  pipeline::VoteInput input;
  input.obj_id = 4;
  const int n = static_cast<int>(votes.size());
  input.points.resize(n, 3);
  Points3f offsets(n, 3);
  for (int i = 0; i < n; ++i) {
    input.points.row(i) = Eigen::RowVector3f(0.0625f * static_cast<float>(i), 0.25f, 1.0f);
    offsets.row(i) = input.points.row(i) - (keypoint + votes[static_cast<std::size_t>(i)]).cast<float>().transpose();
  }
  input.offsets = {offsets};
  std::vector<Eigen::Vector3d> seen;  // the votes p − o, exactly keypoint + votes[i]
  for (int i = 0; i < n; ++i) seen.push_back(keypoint + votes[static_cast<std::size_t>(i)]);

  for (const std::string kernel : {"flat", "gaussian"}) {
    config::ConfigNode params = config::ConfigNode::Map();
    params.Set("kernel", config::ConfigNode::Scalar(kernel, {}, /*quoted=*/true));
    auto voter = registry.Create<pipeline::Voter>("voter/mine", params);
    ASSERT_TRUE(voter.ok()) << voter.status().ToString();
    auto result = (*voter)->Vote(input);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    // The median: the middle of each coordinate's nine values, the keypoint itself.
    const Eigen::Vector3d median = keypoint;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double weight = 0;
    for (const Eigen::Vector3d& a : seen) {
      const double r2 = (a - median).squaredNorm();
      const double w = kernel == "flat" ? (r2 < 0.04 * 0.04 ? 1.0 : 0.0) : std::exp(-0.5 * r2 / (0.04 * 0.04));
      sum += w * a;
      weight += w;
    }
    EXPECT_LT((result->positions.row(0).transpose() - sum / weight).norm(), 1e-12) << kernel;
    // 1e-12: the rounding of the sums. The mean, not the median: (1, 1, 1)/64 m pulls it by mm.
    EXPECT_GT((result->positions.row(0).transpose() - keypoint).norm(), 1e-3) << kernel;
    EXPECT_THAT(result->inlier_counts, ElementsAre(8)) << kernel;
    EXPECT_TRUE(result->field_status[0].ok());
  }

  // The schema's rule refuses options at Create, with the plugin's words.
  config::ConfigNode bad = config::ConfigNode::Map();
  bad.Set("min_votes", config::ConfigNode::Scalar("5"));
  bad.Set("max_votes", config::ConfigNode::Scalar("2"));
  auto refused = registry.Create<pipeline::Voter>("voter/mine", bad);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(), HasSubstr("min_votes (5) exceeds max_votes (2)"));
  // Too few votes for min_votes: the field, and so the object, is degenerate.
  config::ConfigNode many = config::ConfigNode::Map();
  many.Set("min_votes", config::ConfigNode::Scalar("11"));
  auto degenerate = (*registry.Create<pipeline::Voter>("voter/mine", many))->Vote(input);
  ASSERT_FALSE(degenerate.ok());
  EXPECT_EQ(degenerate.status().code(), StatusCode::kDegenerate);
}

}  // namespace
}  // namespace posevote::plugin
