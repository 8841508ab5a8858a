// Tests of PluginSearchPath: order (config, POSEVOTE_PLUGIN_PATH, build tree, install prefix),
// normalisation and de-duplication.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>

#include "posevote/plugin/loader.h"

namespace posevote::plugin {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;

const std::string kBuild = POSEVOTE_BUILD_PLUGIN_DIR;
const std::string kInstall = POSEVOTE_INSTALL_PLUGIN_DIR;

// Sets POSEVOTE_PLUGIN_PATH (or unsets it for nullopt) for one scope, then restores it.
class ScopedPluginPathEnv {
 public:
  explicit ScopedPluginPathEnv(const std::optional<std::string>& value) {
    if (const char* old = std::getenv(kName)) old_ = old;
    if (value) {
      setenv(kName, value->c_str(), 1);
    } else {
      unsetenv(kName);
    }
  }
  ~ScopedPluginPathEnv() {
    if (old_) {
      setenv(kName, old_->c_str(), 1);
    } else {
      unsetenv(kName);
    }
  }
  ScopedPluginPathEnv(const ScopedPluginPathEnv&) = delete;
  ScopedPluginPathEnv& operator=(const ScopedPluginPathEnv&) = delete;

 private:
  static constexpr const char* kName = "POSEVOTE_PLUGIN_PATH";
  std::optional<std::string> old_;
};

TEST(PluginSearchPathTest, ConfigThenEnvironmentThenBuildTreeThenInstallPrefix) {
  ScopedPluginPathEnv env("/env/c::/env/d/");
  EXPECT_THAT(PluginSearchPath({"/cfg/a", "/cfg/b/"}),
              ElementsAre("/cfg/a", "/cfg/b", "/env/c", "/env/d", kBuild, kInstall));
}

TEST(PluginSearchPathTest, WithoutEnvironmentOrConfig) {
  ScopedPluginPathEnv env(std::nullopt);
  EXPECT_THAT(PluginSearchPath({}), ElementsAre(kBuild, kInstall));
  ScopedPluginPathEnv empty_env("");
  EXPECT_THAT(PluginSearchPath({"", "/cfg/a"}), ElementsAre("/cfg/a", kBuild, kInstall));
}

TEST(PluginSearchPathTest, DuplicatesKeepTheirFirstPosition) {
  ScopedPluginPathEnv env("/cfg/a:" + kBuild + "/:/env/e:/env/e/.");
  EXPECT_THAT(PluginSearchPath({"/cfg/a", "/cfg/./a/", kInstall, "/cfg/x/../a"}),
              ElementsAre("/cfg/a", kInstall, kBuild, "/env/e"));
}

TEST(PluginSearchPathTest, ASymlinkToAnEarlierFolderIsADuplicate) {
  const fs::path root = fs::temp_directory_path() / ("posevote_search_path_test_" + std::to_string(getpid()));
  fs::remove_all(root);
  fs::create_directories(root / "real");
  fs::create_directory_symlink(root / "real", root / "alias");
  ScopedPluginPathEnv env((root / "alias").string());
  EXPECT_THAT(PluginSearchPath({(root / "real").string()}), ElementsAre((root / "real").string(), kBuild, kInstall));
  fs::remove_all(root);
}

}  // namespace
}  // namespace posevote::plugin
