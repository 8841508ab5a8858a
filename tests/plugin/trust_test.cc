// Tests of the loader's trust checks (CheckPluginPathTrusted, Loader::LoadFolders): a relative
// search-path entry, a folder or library file writable by group or others, and one owned by
// another user are each refused with the path and the reason, and nothing of them is loaded;
// LoaderOptions::allow_untrusted and POSEVOTE_ALLOW_UNTRUSTED_PLUGINS=1 load them anyway.
// The folders are made by the test (mkdtemp: 0700, owned by the user running it) and given the
// permissions each case needs; the library is a copy of the good fixture (libposevote_alpha.so).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>

#include "posevote/plugin/loader.h"

namespace posevote::plugin {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using util::StatusCode;

// A uid that is neither root nor the user running the tests.
constexpr uid_t kOtherUid = 54321;

// A fresh folder (mkdtemp, mode 0700) holding a copy of the good fixture library, removed with it.
class TrustFolder {
 public:
  TrustFolder() {
    std::string pattern = (fs::temp_directory_path() / "posevote_trust_test_XXXXXX").string();
    PV_CHECK(mkdtemp(pattern.data()) != nullptr);
    path_ = pattern;
    library_ = (path_ / "libposevote_alpha.so").string();
    fs::copy_file(POSEVOTE_FIXTURE_ALPHA, library_);
    PV_CHECK(chmod(library_.c_str(), 0755) == 0);
    // Its manifest, as the build writes it beside the original (the copy is the same file).
    const std::string manifest = ManifestPathFor(library_);
    fs::copy_file(ManifestPathFor(POSEVOTE_FIXTURE_ALPHA), manifest);
    PV_CHECK(chmod(manifest.c_str(), 0644) == 0);
  }
  ~TrustFolder() {
    std::error_code ignored;
    chmod(path_.c_str(), 0700);
    fs::remove_all(path_, ignored);
  }
  TrustFolder(const TrustFolder&) = delete;
  TrustFolder& operator=(const TrustFolder&) = delete;

  std::string path() const { return path_.string(); }
  const std::string& library() const { return library_; }

 private:
  fs::path path_;
  std::string library_;
};

// Sets POSEVOTE_ALLOW_UNTRUSTED_PLUGINS (or unsets it for nullopt) for one scope.
class ScopedAllowEnv {
 public:
  explicit ScopedAllowEnv(const std::optional<std::string>& value) {
    if (const char* old = std::getenv(kName)) old_ = old;
    if (value) {
      setenv(kName, value->c_str(), 1);
    } else {
      unsetenv(kName);
    }
  }
  ~ScopedAllowEnv() {
    if (old_) {
      setenv(kName, old_->c_str(), 1);
    } else {
      unsetenv(kName);
    }
  }
  ScopedAllowEnv(const ScopedAllowEnv&) = delete;
  ScopedAllowEnv& operator=(const ScopedAllowEnv&) = delete;

 private:
  static constexpr const char* kName = "POSEVOTE_ALLOW_UNTRUSTED_PLUGINS";
  std::optional<std::string> old_;
};

// Loads `folders` with a fresh loader; the registry's keys go to `keys`.
util::Status LoadInto(const std::vector<std::string>& folders, std::vector<std::string>& keys,
                      LoaderOptions options = {}) {
  Registry registry;
  Loader loader(options);
  util::Status status = loader.LoadFolders(folders, registry);
  keys = registry.Keys();
  return status;
}

const std::string kRemedy = "; set POSEVOTE_ALLOW_UNTRUSTED_PLUGINS=1 to load it anyway";

TEST(PluginTrustTest, AFolderOfTheUserWithModeSevenHundredLoads) {
  ScopedAllowEnv env(std::nullopt);
  const TrustFolder folder;
  std::vector<std::string> keys;
  const util::Status status = LoadInto({folder.path()}, keys);
  EXPECT_TRUE(status.ok()) << status.ToString();
  EXPECT_THAT(keys, ElementsAre("voter/mean", "voter/median"));
}

TEST(PluginTrustTest, RelativeEntriesAreRefusedEvenWhereTheyExist) {
  ScopedAllowEnv env(std::nullopt);
  const TrustFolder folder;
  const fs::path cwd = fs::current_path();
  fs::current_path(fs::path(folder.path()).parent_path());
  const std::string relative = fs::path(folder.path()).filename().string();
  std::vector<std::string> keys;
  const util::Status status = LoadInto({relative, "./" + relative}, keys);
  fs::current_path(cwd);
  EXPECT_EQ(status.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(status.message(), "plugin folder '" + relative +
                                  "': not trusted: not an absolute path (a relative entry would resolve against the "
                                  "current directory); write it as an absolute path" +
                                  kRemedy + "\nplugin folder './" + relative +
                                  "': not trusted: not an absolute path (a relative entry would resolve against the "
                                  "current directory); write it as an absolute path" +
                                  kRemedy);
  EXPECT_TRUE(keys.empty());
  // PluginSearchPath keeps a relative POSEVOTE_PLUGIN_PATH entry as written, for LoadFolders to refuse.
  setenv("POSEVOTE_PLUGIN_PATH", ("plugins:" + relative).c_str(), 1);
  const std::vector<std::string> search_path = PluginSearchPath({});
  unsetenv("POSEVOTE_PLUGIN_PATH");
  ASSERT_GE(search_path.size(), 2u);
  EXPECT_EQ(search_path[0], "plugins");
  EXPECT_EQ(search_path[1], relative);
}

TEST(PluginTrustTest, FoldersWritableByGroupOrOthersAreRefused) {
  ScopedAllowEnv env(std::nullopt);
  for (const auto& [mode, reason] :
       {std::pair{0770, "writable by group (mode 0770)"}, std::pair{0707, "writable by others (mode 0707)"},
        std::pair{01777, "writable by group (mode 1777)"}}) {
    const TrustFolder folder;
    ASSERT_EQ(chmod(folder.path().c_str(), static_cast<mode_t>(mode)), 0);
    std::vector<std::string> keys;
    const util::Status status = LoadInto({folder.path()}, keys);
    EXPECT_EQ(status.code(), StatusCode::kFailedPrecondition) << reason;
    EXPECT_EQ(status.message(), "plugin folder '" + folder.path() + "': not trusted: " + reason +
                                    "; make it writable by its owner only (chmod go-w)" + kRemedy);
    EXPECT_TRUE(keys.empty()) << reason;
  }
}

TEST(PluginTrustTest, LibraryFilesWritableByGroupOrOthersAreRefused) {
  ScopedAllowEnv env(std::nullopt);
  for (const auto& [mode, reason] :
       {std::pair{0775, "writable by group (mode 0775)"}, std::pair{0757, "writable by others (mode 0757)"}}) {
    const TrustFolder folder;
    ASSERT_EQ(chmod(folder.library().c_str(), static_cast<mode_t>(mode)), 0);
    std::vector<std::string> keys;
    const util::Status status = LoadInto({folder.path()}, keys);
    EXPECT_EQ(status.code(), StatusCode::kFailedPrecondition) << reason;
    EXPECT_EQ(status.message(), "plugin library '" + folder.library() + "': not trusted: " + reason +
                                    "; make it writable by its owner only (chmod go-w)" + kRemedy);
    EXPECT_TRUE(keys.empty()) << reason;
  }
}

// A symlink is judged by what it points to: a trusted link to a writable file is refused.
TEST(PluginTrustTest, ASymlinkToAWritableLibraryIsRefused) {
  ScopedAllowEnv env(std::nullopt);
  const TrustFolder target;
  ASSERT_EQ(chmod(target.library().c_str(), 0777), 0);
  const TrustFolder folder;
  fs::remove(folder.library());
  fs::create_symlink(target.library(), folder.library());
  std::vector<std::string> keys;
  const util::Status status = LoadInto({folder.path()}, keys);
  EXPECT_EQ(status.code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("plugin library '" + folder.library() + "': not trusted: writable by group"));
  EXPECT_TRUE(keys.empty());
}

TEST(PluginTrustTest, FoldersAndLibrariesOwnedByAnotherUserAreRefused) {
  ScopedAllowEnv env(std::nullopt);
  if (geteuid() != 0) GTEST_SKIP() << "only root can give a file to another user";
  const std::string uids = "owned by uid 54321, not by root or the invoking user (uid " + std::to_string(getuid()) +
                           "), so its owner could change what is loaded";
  {
    const TrustFolder folder;
    ASSERT_EQ(chown(folder.path().c_str(), kOtherUid, static_cast<gid_t>(-1)), 0);
    std::vector<std::string> keys;
    const util::Status status = LoadInto({folder.path()}, keys);
    EXPECT_EQ(status.message(), "plugin folder '" + folder.path() + "': not trusted: " + uids + kRemedy);
    EXPECT_TRUE(keys.empty());
  }
  {
    const TrustFolder folder;
    ASSERT_EQ(chown(folder.library().c_str(), kOtherUid, static_cast<gid_t>(-1)), 0);
    std::vector<std::string> keys;
    const util::Status status = LoadInto({folder.path()}, keys);
    EXPECT_EQ(status.message(), "plugin library '" + folder.library() + "': not trusted: " + uids + kRemedy);
    EXPECT_TRUE(keys.empty());
  }
}

TEST(PluginTrustTest, UntrustedPluginsLoadWhenAllowed) {
  const TrustFolder folder;
  ASSERT_EQ(chmod(folder.path().c_str(), 0777), 0);
  ASSERT_EQ(chmod(folder.library().c_str(), 0666 | 0111), 0);
  std::vector<std::string> keys;
  {
    ScopedAllowEnv env(std::nullopt);
    EXPECT_EQ(LoadInto({folder.path()}, keys).code(), StatusCode::kFailedPrecondition);
    const util::Status allowed = LoadInto({folder.path()}, keys, LoaderOptions{.allow_untrusted = true});
    EXPECT_TRUE(allowed.ok()) << allowed.ToString();
    EXPECT_THAT(keys, ElementsAre("voter/mean", "voter/median"));
  }
  {
    ScopedAllowEnv env("1");
    const util::Status allowed = LoadInto({folder.path()}, keys);
    EXPECT_TRUE(allowed.ok()) << allowed.ToString();
    EXPECT_THAT(keys, ElementsAre("voter/mean", "voter/median"));
  }
  for (const char* value : {"0", "yes", "true", ""}) {
    ScopedAllowEnv env(value);
    EXPECT_EQ(LoadInto({folder.path()}, keys).code(), StatusCode::kFailedPrecondition) << value;
  }
}

TEST(PluginTrustTest, CheckPluginPathTrustedOnItsOwn) {
  EXPECT_TRUE(CheckPluginPathTrusted("/", /*is_folder=*/true).ok());
  EXPECT_EQ(CheckPluginPathTrusted("/nonexistent/posevote", true).code(), StatusCode::kIoError);
  EXPECT_EQ(CheckPluginPathTrusted("lib", false).code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(CheckPluginPathTrusted("lib", false).message(), HasSubstr("plugin library 'lib': not trusted"));
  EXPECT_THAT(CheckPluginPathTrusted("/tmp", true).message(), HasSubstr("writable by group (mode 1777)"));
}

}  // namespace
}  // namespace posevote::plugin
