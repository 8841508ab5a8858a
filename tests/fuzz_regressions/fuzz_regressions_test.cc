// Replays every input of fuzz/regressions/<entry>/ through its fuzz entry (fuzz/entries.h): each
// once crashed a fuzz target or broke a parser's contract. The entry must return (no crash, no
// PV_CHECK abort) with a failing status, except for files whose name starts with "valid_"
// (valid inputs that once crashed), which must parse.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include "entries.h"
#include "posevote/config/node.h"

namespace posevote::fuzz {
namespace {

namespace fs = std::filesystem;

const fs::path kRegressions = fs::path(POSEVOTE_SOURCE_DIR) / "fuzz" / "regressions";

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

std::vector<fs::path> Inputs(std::string_view entry) {
  std::vector<fs::path> files;
  std::error_code error;
  for (const fs::directory_entry& file : fs::directory_iterator(kRegressions / entry, error)) {
    if (file.is_regular_file() && file.path().filename() != "README.md") files.push_back(file.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

TEST(FuzzRegressions, EveryFolderNamesAnEntry) {
  ASSERT_TRUE(fs::is_directory(kRegressions));
  for (const fs::directory_entry& folder : fs::directory_iterator(kRegressions)) {
    if (!folder.is_directory()) continue;
    EXPECT_NE(FindEntry(folder.path().filename().string()), nullptr) << folder.path();
  }
}

TEST(FuzzRegressions, EveryCorpusFolderNamesAnEntry) {
  std::set<std::string> names;
  for (const Entry& entry : Entries()) names.insert(std::string(entry.name));
  for (const fs::directory_entry& folder : fs::directory_iterator(fs::path(POSEVOTE_SOURCE_DIR) / "fuzz" / "corpus")) {
    EXPECT_TRUE(names.count(folder.path().filename().string())) << folder.path();
  }
  for (const std::string& name : names) {
    EXPECT_TRUE(fs::is_directory(fs::path(POSEVOTE_SOURCE_DIR) / "fuzz" / "corpus" / name)) << name;
  }
}

class EntryRegressions : public ::testing::TestWithParam<std::string> {};

TEST_P(EntryRegressions, ReplaysWithoutCrashing) {
  const Entry* entry = FindEntry(GetParam());
  ASSERT_NE(entry, nullptr);
  for (const fs::path& file : Inputs(entry->name)) {
    SCOPED_TRACE(file.string());
    const util::Status status = entry->run(ReadAll(file));
    if (file.filename().string().starts_with("valid_")) {
      EXPECT_TRUE(status.ok()) << status.ToString();
    } else {
      EXPECT_FALSE(status.ok()) << "an invalid input parsed";
      EXPECT_FALSE(status.message().empty());
    }
  }
}

// The seed corpus: every seed is a valid file of its kind (the project's own files), so it parses.
TEST_P(EntryRegressions, SeedCorpusParses) {
  const Entry* entry = FindEntry(GetParam());
  ASSERT_NE(entry, nullptr);
  std::size_t seeds = 0;
  for (const fs::directory_entry& file :
       fs::directory_iterator(fs::path(POSEVOTE_SOURCE_DIR) / "fuzz" / "corpus" / std::string(entry->name))) {
    SCOPED_TRACE(file.path().string());
    const util::Status status = entry->run(ReadAll(file.path()));
    EXPECT_TRUE(status.ok()) << status.ToString();
    ++seeds;
  }
  EXPECT_GT(seeds, 0u);
}

// Finding #4 (fuzz/regressions/yaml/valid_emit_nested_block_sequences.yaml), reduced: YAML allows an
// implicit key of at most 1024 characters, so EmitYaml writes a longer key as an explicit "? KEY"
// line. Keys of 999..1030 characters (plain and quoted) in a map nested in a sequence read back
// as the same tree and the same text, and the short keys stay implicit.
TEST(EmitYamlRoundTrip, KeysLongerThanYamlsImplicitKeyLimitReadBack) {
  for (std::size_t length : {998u, 999u, 1000u, 1001u, 1023u, 1024u, 1025u, 1030u, 5000u}) {
    for (const char fill : {'k', '\x08'}) {
      SCOPED_TRACE("length " + std::to_string(length) + (fill == 'k' ? " plain" : " quoted"));
      const std::string key(length, fill);
      config::ConfigNode inner = config::ConfigNode::Map();
      inner.Set(key, config::ConfigNode::Scalar("v"));
      inner.Set("short", config::ConfigNode::Scalar("w"));
      config::ConfigNode root = config::ConfigNode::Map();
      config::ConfigNode list_node = config::ConfigNode::Sequence();
      list_node.Append(inner);
      root.Set("list", list_node);
      const std::string emitted = config::EmitYaml(root);
      util::Diagnostics diagnostics;
      const std::optional<config::ConfigNode> reread = config::ParseYamlString(emitted, "emitted.yaml", diagnostics);
      ASSERT_TRUE(reread.has_value()) << diagnostics.ToString();
      const config::ConfigNode* list = reread->Find("list");
      ASSERT_NE(list, nullptr);
      ASSERT_TRUE(list->is_sequence());
      ASSERT_EQ(list->items().size(), 1u);
      const config::ConfigNode* value = list->items()[0].Find(key);
      ASSERT_NE(value, nullptr);
      EXPECT_EQ(value->scalar(), "v");
      EXPECT_EQ(config::EmitYaml(*reread), emitted);
      const bool explicit_key = emitted.find("? ") != std::string::npos;
      const std::size_t written = fill == 'k' ? length : 4 * length + 2;  // \x08 escapes and quotes
      EXPECT_EQ(explicit_key, written > 1000) << "written key of " << written << " characters";
      EXPECT_NE(emitted.find("short: w"), std::string::npos);
    }
  }
}

std::vector<std::string> EntryNames() {
  std::vector<std::string> names;
  for (const Entry& entry : Entries()) names.emplace_back(entry.name);
  return names;
}

INSTANTIATE_TEST_SUITE_P(AllEntries, EntryRegressions, ::testing::ValuesIn(EntryNames()),
                         [](const ::testing::TestParamInfo<std::string>& param) { return param.param; });

}  // namespace
}  // namespace posevote::fuzz
