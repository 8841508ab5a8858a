// Tests of the ABI record check and of the register-function wrapper behind
// POSEVOTE_PLUGIN_LIBRARY (in process; loader_test.cc goes through dlopen).
#include "posevote/plugin/abi.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

namespace posevote::plugin {
namespace {

TEST(HostAbiTest, DescribesThisBuild) {
  const PosevotePluginAbi host = HostAbi("voting");
  EXPECT_EQ(host.abi_version, static_cast<std::uint32_t>(POSEVOTE_PLUGIN_ABI_VERSION));
  EXPECT_EQ(host.cxx11_abi, static_cast<std::uint32_t>(_GLIBCXX_USE_CXX11_ABI));
  EXPECT_EQ(host.sizeof_string, sizeof(std::string));
  EXPECT_EQ(host.sizeof_registry, sizeof(Registry));
  EXPECT_EQ(host.sizeof_plugin_info, sizeof(PluginInfo));
  EXPECT_EQ(host.sizeof_config_node, sizeof(config::ConfigNode));
  EXPECT_STREQ(host.compiler, __VERSION__);
  EXPECT_STREQ(host.family, "voting");
}

TEST(AbiMismatchTest, SameBuildMatchesWhateverTheFamily) {
  EXPECT_EQ(AbiMismatch(HostAbi("voting"), HostAbi("solvers")), "");
}

TEST(AbiMismatchTest, AbiVersionDifferenceIsReportedAlone) {
  PosevotePluginAbi library = HostAbi();
  library.abi_version = 999;
  library.sizeof_string += 8;  // not compared: the record layout may differ across versions
  EXPECT_EQ(AbiMismatch(library, HostAbi()),
            "abi_version 999 (library) vs " + std::to_string(POSEVOTE_PLUGIN_ABI_VERSION) + " (framework)");
}

TEST(AbiMismatchTest, ListsEverySizeThatDiffers) {
  const PosevotePluginAbi host = HostAbi();
  PosevotePluginAbi library = host;
  library.sizeof_string = host.sizeof_string + 8;
  library.sizeof_config_node = host.sizeof_config_node + 8;
  EXPECT_EQ(AbiMismatch(library, host), "sizeof(std::string) " + std::to_string(host.sizeof_string + 8) +
                                            " (library) vs " + std::to_string(host.sizeof_string) + " (framework); " +
                                            "sizeof(ConfigNode) " + std::to_string(host.sizeof_config_node + 8) +
                                            " (library) vs " + std::to_string(host.sizeof_config_node) +
                                            " (framework)");
}

TEST(AbiMismatchTest, CompilerIsNamedOnlyBesideARealDifference) {
  PosevotePluginAbi library = HostAbi();
  library.compiler = "clang version 99";
  EXPECT_EQ(AbiMismatch(library, HostAbi()), "");
  library.cxx11_abi = 0;
  EXPECT_EQ(AbiMismatch(library, HostAbi()),
            "cxx11_abi 0 (library) vs 1 (framework); compiler 'clang version 99' (library) vs '" __VERSION__
            "' (framework)");
  library.compiler = nullptr;
  EXPECT_EQ(AbiMismatch(library, HostAbi()),
            "cxx11_abi 0 (library) vs 1 (framework); compiler '(null)' (library) vs '" __VERSION__ "' (framework)");
}

TEST(RunRegisterTest, SuccessReturnsZeroAndLeavesTheBufferAlone) {
  Registry registry;
  char error[16] = "untouched";
  EXPECT_EQ(detail::RunRegister([](Registry&) { return util::Status::Ok(); }, &registry, error, sizeof(error)), 0);
  EXPECT_STREQ(error, "untouched");
}

TEST(RunRegisterTest, FailureStatusBecomesItsMessage) {
  Registry registry;
  char error[64] = {};
  EXPECT_EQ(
      detail::RunRegister([](Registry&) { return util::Internal("no weights"); }, &registry, error, sizeof(error)), 1);
  EXPECT_STREQ(error, "no weights");
}

TEST(RunRegisterTest, ExceptionsAreCaughtAndDescribed) {
  Registry registry;
  char error[64] = {};
  auto throws_runtime_error = [](Registry&) -> util::Status { throw std::runtime_error("bad table"); };
  EXPECT_EQ(detail::RunRegister(throws_runtime_error, &registry, error, sizeof(error)), 1);
  EXPECT_STREQ(error, "exception: bad table");
  auto throws_int = [](Registry&) -> util::Status { throw 7; };
  EXPECT_EQ(detail::RunRegister(throws_int, &registry, error, sizeof(error)), 1);
  EXPECT_STREQ(error, "unknown exception");
}

TEST(RunRegisterTest, NullRegistryAndShortBuffer) {
  char error[8] = {};
  EXPECT_EQ(detail::RunRegister([](Registry&) { return util::Status::Ok(); }, nullptr, error, sizeof(error)), 1);
  EXPECT_STREQ(error, "null re");  // cut to the buffer, always terminated
  EXPECT_EQ(detail::RunRegister([](Registry&) { return util::Internal("x"); }, nullptr, nullptr, 0), 1);
}

}  // namespace
}  // namespace posevote::plugin
