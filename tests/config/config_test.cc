// Tests of the config module: YAML parsing into ConfigNode (marks, duplicates, anchors, syntax
// errors, files), schema resolution (every error class with its exact FILE:LINE:COL text),
// components through the real plugin::Registry, Describe, EmitYaml round trips, `--set`
// overrides, and robustness on truncated and mangled input.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/config/schema.h"
#include "posevote/plugin/plugin.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/diagnostics.h"

namespace posevote::config {
namespace {

using util::Diagnostics;

// --- Test plugins and the pipeline schema ----------------------------------------------------

template <typename Options>
class TestPlugin : public plugin::Plugin {
 public:
  explicit TestPlugin(const Options& options) : options(options) {}
  Options options;
};

struct NoOptions {};

ComponentConfig Named(std::string type) {
  ComponentConfig component;
  component.type = std::move(type);
  return component;
}

struct WvwvOptions {
  int top_k = 80;
  std::string weighting = "confidence";
};
OptionsSchema<WvwvOptions> WvwvSchema() {
  OptionsSchema<WvwvOptions> s;
  s.Add("top_k", &WvwvOptions::top_k).Range(1, 1000).Help("points kept per keypoint");
  s.Add("weighting", &WvwvOptions::weighting).Choices({"confidence", "uniform"}).Help("vote weights");
  return s;
}

struct MeanShiftOptions {
  double bandwidth_m = 0.04;
  int max_iterations = 300;
};
OptionsSchema<MeanShiftOptions> MeanShiftSchema() {
  OptionsSchema<MeanShiftOptions> s;
  s.Add("bandwidth_m", &MeanShiftOptions::bandwidth_m).Unit("m").Min(1e-6).Help("Gaussian kernel bandwidth h");
  s.Add("max_iterations", &MeanShiftOptions::max_iterations).Min(1).Help("iteration cap");
  return s;
}

struct RefinerOptions {
  std::string loss = "huber";
  double scale_m = 0.01;
  std::vector<double> weights = {1.0, 0.5};
};
OptionsSchema<RefinerOptions> RefinerSchema() {
  OptionsSchema<RefinerOptions> s;
  s.Add("loss", &RefinerOptions::loss).Choices({"huber", "cauchy", "none"});
  s.Add("scale_m", &RefinerOptions::scale_m).Unit("m").Range(1e-4, 1.0).Help("robust loss scale");
  s.Add("weights", &RefinerOptions::weights).Min(0).Help("per-term weights");
  return s;
}

struct BackboneOptions {
  double width = 1.0;
  int neighbours = 16;
};
OptionsSchema<BackboneOptions> BackboneSchema() {
  OptionsSchema<BackboneOptions> s;
  s.Add("width", &BackboneOptions::width).Min(0.1);
  s.Add("neighbours", &BackboneOptions::neighbours).Min(1);
  return s;
}

struct FusionOptions {
  int dim = 512;
  int heads = 2;
  int layers = 1;
};
OptionsSchema<FusionOptions> FusionSchema() {
  OptionsSchema<FusionOptions> s;
  s.Add("dim", &FusionOptions::dim).Min(1);
  s.Add("heads", &FusionOptions::heads).Min(1);
  s.Add("layers", &FusionOptions::layers).Min(1);
  return s;
}

struct HeadOptions {
  int keypoints = 8;
  bool center = true;
  bool confidence = false;
};
OptionsSchema<HeadOptions> HeadSchema() {
  OptionsSchema<HeadOptions> s;
  s.Add("keypoints", &HeadOptions::keypoints).Min(1);
  s.Add("center", &HeadOptions::center);
  s.Add("confidence", &HeadOptions::confidence);
  return s;
}

struct FusionItemKeys {
  std::string at;
};
std::shared_ptr<const ParamSchema> FusionItemKeySchema() {
  OptionsSchema<FusionItemKeys> s;
  s.Add("at", &FusionItemKeys::at).Choices({"ds0", "ds1", "ds2", "ds3", "up0", "up1", "up2", "up3"}).Required();
  return s.shared_schema();
}

struct LearnedOptions {
  std::string weights;
  ComponentConfig rgb_backbone;
  ComponentConfig point_backbone;
  std::vector<ComponentConfig> fusion;
  ComponentConfig final_fusion;
  ComponentConfig head = Named("head/keypoint_offsets");
};
OptionsSchema<LearnedOptions> LearnedSchema() {
  OptionsSchema<LearnedOptions> s;
  s.Add("weights", &LearnedOptions::weights).Required().Help("TorchScript weights file");
  s.Add("rgb_backbone", &LearnedOptions::rgb_backbone).Kind("backbone").Required();
  s.Add("point_backbone", &LearnedOptions::point_backbone).Kind("backbone").Required();
  s.Add("fusion", &LearnedOptions::fusion).Kind("fusion").ItemKeys(FusionItemKeySchema());
  s.Add("final_fusion", &LearnedOptions::final_fusion).Kind("fusion");
  s.Add("head", &LearnedOptions::head).Kind("head");
  return s;
}

struct ObjectsOptions {
  std::string from = "dataset";
  std::string models_dir;
};
struct PreprocessOptions {
  int num_points = 12800;
  bool fill_holes = false;
  std::string normals = "reference";
};
struct PipelineOptions {
  int posevote = 1;
  std::vector<std::string> plugin_path;
  ObjectsOptions objects;
  PreprocessOptions preprocess;
  ComponentConfig predictor;
  ComponentConfig voter;
  ComponentConfig solver = Named("solver/kabsch");
  ComponentConfig refiner;
};
OptionsSchema<PipelineOptions> PipelineSchema() {
  OptionsSchema<ObjectsOptions> objects;
  objects.Add("from", &ObjectsOptions::from).Choices({"dataset", "models"}).Help("where object models come from");
  objects.Add("models_dir", &ObjectsOptions::models_dir).Help("models folder when from: models");
  OptionsSchema<PreprocessOptions> preprocess;
  preprocess.Add("num_points", &PreprocessOptions::num_points).Min(1).Help("points sampled per crop");
  preprocess.Add("fill_holes", &PreprocessOptions::fill_holes);
  preprocess.Add("normals", &PreprocessOptions::normals).Choices({"reference", "estimate", "none"});
  OptionsSchema<PipelineOptions> s;
  s.Add("posevote", &PipelineOptions::posevote).Range(1, 1).Help("config format version");
  s.Add("plugin_path", &PipelineOptions::plugin_path).Help("extra plugin folders");
  s.AddNested("objects", &PipelineOptions::objects, objects);
  s.AddNested("preprocess", &PipelineOptions::preprocess, preprocess);
  s.Add("predictor", &PipelineOptions::predictor).Kind("predictor").Required();
  s.Add("voter", &PipelineOptions::voter).Kind("voter").Required();
  s.Add("solver", &PipelineOptions::solver).Kind("solver");
  s.Add("refiner", &PipelineOptions::refiner).Kind("refiner");
  return s;
}

template <typename Options>
void AddPlugin(plugin::Registry& registry, const std::string& key, OptionsSchema<Options> schema) {
  ASSERT_TRUE(
      registry.Add(plugin::MakePluginInfo<TestPlugin<Options>, Options>(key, "test plugin", std::move(schema))).ok());
}

class ConfigTest : public ::testing::Test {
 protected:
  void SetUp() override {
    AddPlugin(registry_, "voter/wvwv", WvwvSchema());
    AddPlugin(registry_, "voter/meanshift", MeanShiftSchema());
    AddPlugin(registry_, "solver/kabsch", OptionsSchema<NoOptions>());
    AddPlugin(registry_, "solver/umeyama", OptionsSchema<NoOptions>());
    AddPlugin(registry_, "refiner/ceres", RefinerSchema());
    AddPlugin(registry_, "backbone/resnet34_psp", BackboneSchema());
    AddPlugin(registry_, "backbone/randla", BackboneSchema());
    AddPlugin(registry_, "fusion/dftr", FusionSchema());
    AddPlugin(registry_, "fusion/densefusion", OptionsSchema<NoOptions>());
    AddPlugin(registry_, "head/keypoint_offsets", HeadSchema());
    AddPlugin(registry_, "predictor/learned", LearnedSchema());
  }

  // Parses `text` (named test.yaml), expecting no errors.
  static ConfigNode Parse(const std::string& text) {
    Diagnostics d;
    std::optional<ConfigNode> node = ParseYamlString(text, "test.yaml", d);
    EXPECT_TRUE(node.has_value()) << d.ToString();
    EXPECT_TRUE(d.empty()) << d.ToString();
    return node ? *node : ConfigNode::Null();
  }
  // The diagnostics of parsing `text`, which must fail.
  static std::string ParseErrors(const std::string& text) {
    Diagnostics d;
    EXPECT_FALSE(ParseYamlString(text, "test.yaml", d).has_value()) << text;
    return d.ToString();
  }
  // The diagnostics of parsing and resolving `text` against `schema`.
  std::string ResolveErrors(const ParamSchema& schema, const std::string& text) const {
    Diagnostics d;
    std::optional<ConfigNode> node = ParseYamlString(text, "test.yaml", d);
    if (node) schema.Resolve(*node, "", &registry_, d);
    return d.ToString();
  }
  ConfigNode ResolveOk(const ParamSchema& schema, const std::string& text) const {
    Diagnostics d;
    ConfigNode resolved = schema.Resolve(Parse(text), "", &registry_, d);
    EXPECT_TRUE(d.empty()) << d.ToString();
    return resolved;
  }
  static std::string PipelineText() {
    std::ifstream in(std::string(POSEVOTE_SOURCE_DIR) + "/tests/config/data/pipeline.yaml");
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }

  plugin::Registry registry_;
  OptionsSchema<PipelineOptions> pipeline_ = PipelineSchema();
};

// Same tree: types, keys in order, scalar text, and scalars that read the same (int/float/bool/string).
::testing::AssertionResult SameTree(const ConfigNode& a, const ConfigNode& b, const std::string& path = "<root>") {
  if (a.type() != b.type()) {
    return ::testing::AssertionFailure() << path << ": " << ConfigNode::TypeName(a.type()) << " vs "
                                         << ConfigNode::TypeName(b.type());
  }
  if (a.is_scalar()) {
    if (a.scalar() != b.scalar() || a.AsInt() != b.AsInt() || a.AsFloat() != b.AsFloat() || a.AsBool() != b.AsBool()) {
      return ::testing::AssertionFailure() << path << ": '" << a.scalar() << "' (quoted " << a.quoted() << ") vs '"
                                           << b.scalar() << "' (quoted " << b.quoted() << ")";
    }
  } else if (a.is_sequence()) {
    if (a.items().size() != b.items().size()) return ::testing::AssertionFailure() << path << ": sequence sizes differ";
    for (std::size_t i = 0; i < a.items().size(); ++i) {
      auto r = SameTree(a.items()[i], b.items()[i], ItemPath(path, i));
      if (!r) return r;
    }
  } else if (a.is_map()) {
    if (a.Keys() != b.Keys()) return ::testing::AssertionFailure() << path << ": keys differ";
    for (std::size_t i = 0; i < a.entries().size(); ++i) {
      auto r = SameTree(a.entries()[i].value, b.entries()[i].value, ChildPath(path, a.entries()[i].key));
      if (!r) return r;
    }
  }
  return ::testing::AssertionSuccess();
}

// A file in a fresh temporary folder, removed with it.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "posevote_config_test_XXXXXX").string();
    PV_CHECK(mkdtemp(pattern.data()) != nullptr);
    path_ = pattern;
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string Write(const std::string& name, const std::string& text) const {
    const std::string file = (path_ / name).string();
    std::ofstream(file) << text;
    return file;
  }
  std::string path() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

// --- Parsing ---------------------------------------------------------------------------------

TEST_F(ConfigTest, ParseKeepsOneBasedMarksAndOrder) {
  const ConfigNode root = Parse("b: 1\na:\n  c: [x, y]\n");
  ASSERT_TRUE(root.is_map());
  EXPECT_EQ(root.Keys(), (std::vector<std::string>{"b", "a"}));
  EXPECT_EQ(root.mark().ToString(), "test.yaml:1:1");
  EXPECT_EQ(root.entries()[0].key_mark.ToString(), "test.yaml:1:1");
  EXPECT_EQ(root.Find("b")->mark().ToString(), "test.yaml:1:4");
  const ConfigNode& c = *root.Find("a")->Find("c");
  EXPECT_EQ(c.mark().ToString(), "test.yaml:3:6");
  ASSERT_EQ(c.items().size(), 2u);
  EXPECT_EQ(c.items()[1].mark().ToString(), "test.yaml:3:10");
  EXPECT_EQ(root.Find("a")->entries()[0].key_mark.ToString(), "test.yaml:3:3");
}

TEST_F(ConfigTest, ParseQuotedScalarsAndNulls) {
  const ConfigNode root = Parse(
      "a: \"1\"\nb: '1'\nc: 1\nd: ~\ne: null\nf: Null\ng: NULL\nh:\ni: ''\nj: !!str 5\nk: \"null\"\nl: |\n  text\n");
  EXPECT_TRUE(root.Find("a")->quoted());
  EXPECT_FALSE(root.Find("a")->AsInt().has_value());
  EXPECT_TRUE(root.Find("b")->quoted());
  EXPECT_FALSE(root.Find("c")->quoted());
  EXPECT_EQ(root.Find("c")->AsInt(), 1);
  for (const char* key : {"d", "e", "f", "g", "h"}) EXPECT_TRUE(root.Find(key)->is_null()) << key;
  ASSERT_TRUE(root.Find("i")->is_scalar());
  EXPECT_EQ(root.Find("i")->scalar(), "");
  EXPECT_TRUE(root.Find("j")->quoted());
  EXPECT_EQ(root.Find("k")->scalar(), "null");
  EXPECT_EQ(root.Find("l")->scalar(), "text\n");
  EXPECT_TRUE(root.Find("l")->quoted());
}

TEST_F(ConfigTest, DuplicateKeysNameBothPositionsAndAreAllReported) {
  EXPECT_EQ(ParseErrors("a: 1\nb:\n  x: 1\n  x: 2\na: 3\n"),
            "test.yaml:4:3: error: b.x: duplicate key 'x' (first defined at test.yaml:3:3)\n"
            "test.yaml:5:1: error: a: duplicate key 'a' (first defined at test.yaml:1:1)\n");
  EXPECT_EQ(ParseErrors("- {k: 1, k: 2}\n"),
            "test.yaml:1:10: error: [0].k: duplicate key 'k' (first defined at test.yaml:1:4)\n");
}

// Maps beyond the size at which the duplicate check switches from a scan to a hash index
// (yaml_parse.cc's kIndexedMapSize, 16): a duplicate of the first, a middle and the last key is found
// at every size around the switch and in a map of 100 000 keys, each naming both positions.
TEST_F(ConfigTest, DuplicateKeysInLargeMapsNameBothPositions) {
  for (const int num_keys : {1, 2, 14, 15, 16, 17, 18, 33, 100000}) {
    std::string text;
    for (int i = 0; i < num_keys; ++i) text += "k" + std::to_string(i) + ": " + std::to_string(i) + "\n";
    Diagnostics clean;
    EXPECT_TRUE(ParseYamlString(text, "test.yaml", clean).has_value()) << num_keys << ": " << clean.ToString();
    const int middle = num_keys / 2;
    const int last = num_keys - 1;
    text += "k0: again\nk" + std::to_string(middle) + ": again\nk" + std::to_string(last) + ": again\n";
    const auto error = [](int at_line, int key) {
      return "test.yaml:" + std::to_string(at_line) + ":1: error: k" + std::to_string(key) + ": duplicate key 'k" +
             std::to_string(key) + "' (first defined at test.yaml:" + std::to_string(key + 1) + ":1)\n";
    };
    EXPECT_EQ(ParseErrors(text), error(num_keys + 1, 0) + error(num_keys + 2, middle) + error(num_keys + 3, last))
        << num_keys;
  }
  // Inside a nested map of more than 16 keys, and a flow map.
  std::string nested = "outer:\n";
  for (int i = 0; i < 40; ++i) nested += "  k" + std::to_string(i) + ": " + std::to_string(i) + "\n";
  nested += "  k39: again\n";
  EXPECT_EQ(ParseErrors(nested),
            "test.yaml:42:3: error: outer.k39: duplicate key 'k39' (first defined at test.yaml:41:3)\n");
  std::string flow = "{";
  for (int i = 0; i < 20; ++i) flow += "k" + std::to_string(i) + ": 1, ";
  flow += "k7: 2}\n";
  EXPECT_EQ(ParseErrors(flow), "test.yaml:1:152: error: k7: duplicate key 'k7' (first defined at test.yaml:1:51)\n");
}

// 256 levels of maps and sequences parse; one more is refused with the limit named, at the
// collection that starts the 257th level, whatever the style. yaml-cpp's own guard (2000 levels,
// message "bad file") is never reached, and 100 000 unclosed '[' end in the same clear error.
TEST_F(ConfigTest, NestingDeeperThanTheLimitIsRefused) {
  const auto repeat = [](const std::string& part, int n) {
    std::string out;
    for (int i = 0; i < n; ++i) out += part;
    return out;
  };
  const ConfigNode deepest = Parse(repeat("[", 256) + "x" + repeat("]", 256) + "\n");
  const ConfigNode* node = &deepest;
  int levels = 0;
  for (; node->is_sequence(); node = &node->items()[0]) ++levels;
  EXPECT_EQ(levels, 256);
  EXPECT_EQ(node->scalar(), "x");
  const std::string kLimit = ": error: maps and sequences nested deeper than 256 levels (the limit of a config)\n";
  EXPECT_EQ(ParseErrors(repeat("[", 257) + "x" + repeat("]", 257) + "\n"), "test.yaml:1:257" + kLimit);
  // Unclosed: yaml-cpp's marks of flow starts still waiting for their end lag behind (its
  // column here is 129), so only the line and the message are asserted.
  const std::string unclosed = ParseErrors(repeat("[", 100000));
  EXPECT_TRUE(unclosed.starts_with("test.yaml:1:") && unclosed.ends_with(kLimit) &&
              std::count(unclosed.begin(), unclosed.end(), '\n') == 1)
      << unclosed;
  EXPECT_EQ(ParseErrors(repeat("{a: ", 10000) + "1" + repeat("}", 10000) + "\n"), "test.yaml:1:1025" + kLimit);
  EXPECT_EQ(ParseErrors(repeat("- ", 300) + "x\n"), "test.yaml:1:513" + kLimit);
  std::string block;
  for (int i = 0; i < 300; ++i) block += std::string(static_cast<std::size_t>(i), ' ') + "a:\n";
  EXPECT_EQ(ParseErrors(block), "test.yaml:257:257" + kLimit);
  // An override is parsed by the same code: its error points into the --set text.
  ConfigNode root = ConfigNode::Map();
  Diagnostics d;
  EXPECT_FALSE(ApplyOverride(root, "x=" + repeat("[", 100000), 1, d));
  EXPECT_TRUE(d.ToString().starts_with("--set:1:") && d.ToString().ends_with(": error: x" + kLimit.substr(7)) &&
              d.num_errors() == 1)
      << d.ToString();
}

// An alias copies its anchored subtree: a copy that would end deeper than 256 levels is refused
// like a deep document (the copy's height counts, not just where the alias stands).
TEST_F(ConfigTest, AliasesCannotNestPastTheLimit) {
  const auto repeat = [](const std::string& part, int n) {
    std::string out;
    for (int i = 0; i < n; ++i) out += part;
    return out;
  };
  const std::string anchored = "a: &deep " + repeat("[", 200) + "x" + repeat("]", 200) + "\n";
  const ConfigNode ok = Parse(anchored + "b: " + repeat("[", 55) + "*deep" + repeat("]", 55) + "\n");
  EXPECT_TRUE(ok.Find("b")->is_sequence());
  EXPECT_EQ(ParseErrors(anchored + "b: " + repeat("[", 57) + "*deep" + repeat("]", 57) + "\n"),
            "test.yaml:2:61: error: b" + repeat("[0]", 57) +
                ": alias '*deep' would nest maps and sequences deeper than 256 levels here\n");
}

TEST_F(ConfigTest, AnchorsAndAliasesAreCopied) {
  const ConfigNode root = Parse("base: &b {top_k: 40}\nvoter: *b\nname: &n wvwv\nother: *n\n");
  const ConfigNode& voter = *root.Find("voter");
  ASSERT_TRUE(voter.is_map());
  EXPECT_EQ(voter.Find("top_k")->scalar(), "40");
  // The copy is marked where the alias stands; its inside keeps the anchored node's marks.
  EXPECT_EQ(voter.mark().ToString(), "test.yaml:2:8");
  EXPECT_EQ(voter.Find("top_k")->mark().ToString(), "test.yaml:1:18");
  EXPECT_EQ(root.Find("other")->scalar(), "wvwv");
}

TEST_F(ConfigTest, BadAliasesAreErrors) {
  EXPECT_EQ(ParseErrors("a: *nowhere\n"), "test.yaml:1:4: error: invalid YAML: the referenced anchor is not defined\n");
  EXPECT_EQ(ParseErrors("a: &x [1, *x]\n"),
            "test.yaml:1:11: error: a[1]: alias '*x' refers to a node that contains it (recursive aliases are not "
            "supported)\n");
}

TEST_F(ConfigTest, AliasExpansionIsCapped) {
  std::string text = "l0: &l0 [x, x, x, x, x, x, x, x, x, x]\n";
  for (int i = 1; i <= 7; ++i) {
    const std::string prev = "*l" + std::to_string(i - 1);
    text += "l" + std::to_string(i) + ": &l" + std::to_string(i) + " [" + prev;
    for (int j = 1; j < 10; ++j) text += ", " + prev;
    text += "]\n";
  }
  const std::string errors = ParseErrors(text);
  EXPECT_EQ(errors, "test.yaml:5:30: error: l4[4]: aliases expand to more than 65536 nodes\n");
}

TEST_F(ConfigTest, SyntaxErrorsHaveTheirPosition) {
  EXPECT_EQ(ParseErrors("a: [1,\n"), "test.yaml:2:1: error: invalid YAML: end of sequence flow not found\n");
  EXPECT_EQ(ParseErrors("a: b: c\n"), "test.yaml:1:5: error: invalid YAML: illegal map value\n");
  EXPECT_EQ(ParseErrors("a:\n  - x\n - y\n"), "test.yaml:3:2: error: invalid YAML: end of map not found\n");
}

TEST_F(ConfigTest, NonScalarKeysAreErrors) {
  EXPECT_EQ(ParseErrors("? [1]\n: 2\n"), "test.yaml:1:3: error: map keys must be scalars, got a sequence\n");
}

TEST_F(ConfigTest, EmptyDocumentsAreErrors) {
  for (const char* text : {"", "# only a comment\n", "---\n", "~\n", "\n\n"}) {
    EXPECT_EQ(ParseErrors(text), "test.yaml: error: file is empty\n") << text;
  }
}

TEST_F(ConfigTest, OnlyOneDocument) {
  EXPECT_EQ(ParseErrors("a: 1\n---\nb: 2\n"),
            "test.yaml:2:1: error: a second YAML document starts here; a config holds exactly one\n");
  // A document end marker alone is not a second document.
  EXPECT_TRUE(Parse("a: 1\n...\n").is_map());
}

TEST_F(ConfigTest, ParseFileNamesTheFile) {
  const TempDir dir;
  const std::string good = dir.Write("good.yaml", "voter: {type: voter/wvwv}\n");
  Diagnostics d;
  std::optional<ConfigNode> root = ParseYamlFile(good, d);
  ASSERT_TRUE(root.has_value()) << d.ToString();
  EXPECT_EQ(root->Find("voter")->Find("type")->mark().ToString(), good + ":1:15");

  const std::string empty = dir.Write("empty.yaml", "");
  Diagnostics empty_d;
  EXPECT_FALSE(ParseYamlFile(empty, empty_d).has_value());
  EXPECT_EQ(empty_d.ToString(), empty + ": error: file is empty\n");

  Diagnostics missing_d;
  EXPECT_FALSE(ParseYamlFile(dir.path() + "/missing.yaml", missing_d).has_value());
  EXPECT_EQ(missing_d.ToString(), dir.path() + "/missing.yaml: error: cannot open file: No such file or directory\n");

  Diagnostics dir_d;
  EXPECT_FALSE(ParseYamlFile(dir.path(), dir_d).has_value());
  EXPECT_EQ(dir_d.ToString(), dir.path() + ": error: cannot read file: Is a directory\n");

  Diagnostics not_dir_d;
  EXPECT_FALSE(ParseYamlFile(good + "/inside.yaml", not_dir_d).has_value());
  EXPECT_EQ(not_dir_d.ToString(), good + "/inside.yaml: error: cannot open file: Not a directory\n");

  const std::string bad = dir.Write("bad.yaml", "a: 1\nb: [\n");
  Diagnostics bad_d;
  EXPECT_FALSE(ParseYamlFile(bad, bad_d).has_value());
  EXPECT_EQ(bad_d.ToString(), bad + ":3:1: error: invalid YAML: end of sequence flow not found\n");
}

TEST_F(ConfigTest, UnreadableFileNamesTheReason) {
  if (geteuid() == 0) GTEST_SKIP() << "root reads files whatever their permissions";
  const TempDir dir;
  const std::string file = dir.Write("secret.yaml", "a: 1\n");
  ASSERT_EQ(chmod(file.c_str(), 0), 0);
  Diagnostics d;
  EXPECT_FALSE(ParseYamlFile(file, d).has_value());
  EXPECT_EQ(d.ToString(), file + ": error: cannot open file: Permission denied\n");
}

// --- Resolve: values -------------------------------------------------------------------------

TEST_F(ConfigTest, NullMeansAllDefaultsInSchemaOrder) {
  Diagnostics d;
  const ConfigNode resolved = MeanShiftSchema().schema().Resolve(ConfigNode::Null(), "voter.params", nullptr, d);
  EXPECT_TRUE(d.empty()) << d.ToString();
  EXPECT_EQ(resolved.Keys(), (std::vector<std::string>{"bandwidth_m", "max_iterations"}));
  EXPECT_EQ(resolved.Find("bandwidth_m")->scalar(), "0.04");
  const MeanShiftOptions options = MeanShiftSchema().Read(resolved);
  EXPECT_EQ(options.bandwidth_m, 0.04);
  EXPECT_EQ(options.max_iterations, 300);
}

TEST_F(ConfigTest, IntIsAcceptedWhereAFloatIsExpected) {
  const auto schema = MeanShiftSchema();
  const ConfigNode resolved = ResolveOk(schema.schema(), "max_iterations: 10\nbandwidth_m: 1\n");
  // Schema order, the int kept as written.
  EXPECT_EQ(resolved.Keys(), (std::vector<std::string>{"bandwidth_m", "max_iterations"}));
  EXPECT_EQ(resolved.Find("bandwidth_m")->scalar(), "1");
  EXPECT_EQ(schema.Read(resolved).bandwidth_m, 1.0);
  EXPECT_EQ(schema.Read(resolved).max_iterations, 10);
}

TEST_F(ConfigTest, EachValueErrorHasItsMessage) {
  const auto schema = MeanShiftSchema();
  EXPECT_EQ(ResolveErrors(schema.schema(), "max_iterations: 0.5\n"),
            "test.yaml:1:17: error: max_iterations: expected an int, got the float 0.5\n");
  EXPECT_EQ(ResolveErrors(schema.schema(), "max_iterations: \"3\"\n"),
            "test.yaml:1:17: error: max_iterations: expected an int, got the string \"3\"\n");
  EXPECT_EQ(ResolveErrors(schema.schema(), "max_iterations: 3000000000\n"),
            "test.yaml:1:17: error: max_iterations: the int 3000000000 does not fit in 32 bits\n");
  EXPECT_EQ(ResolveErrors(schema.schema(), "max_iterations: 99999999999999999999\n"),
            "test.yaml:1:17: error: max_iterations: the int 99999999999999999999 does not fit in 64 bits\n");
  EXPECT_EQ(ResolveErrors(schema.schema(), "bandwidth_m: wide\n"),
            "test.yaml:1:14: error: bandwidth_m: expected a float, got 'wide'\n");
  EXPECT_EQ(ResolveErrors(schema.schema(), "bandwidth_m: [1]\n"),
            "test.yaml:1:14: error: bandwidth_m: expected a float, got a sequence\n");
  EXPECT_EQ(ResolveErrors(schema.schema(), "bandwidth_m: 0\n"),
            "test.yaml:1:14: error: bandwidth_m: 0 m is out of range: expected a value >= 1e-06 m\n");
  EXPECT_EQ(ResolveErrors(schema.schema(), "max_iterations: -1\n"),
            "test.yaml:1:17: error: max_iterations: -1 is out of range: expected a value >= 1\n");
  EXPECT_EQ(ResolveErrors(RefinerSchema().schema(), "scale_m: 2.5\n"),
            "test.yaml:1:10: error: scale_m: 2.5 m is out of range: expected a value in [1e-04, 1] m\n");
  EXPECT_EQ(ResolveErrors(HeadSchema().schema(), "center: maybe\n"),
            "test.yaml:1:9: error: center: expected a bool (true or false), got 'maybe'\n");
  EXPECT_EQ(ResolveErrors(HeadSchema().schema(), "center: 1\n"),
            "test.yaml:1:9: error: center: expected a bool (true or false), got the int 1\n");
}

TEST_F(ConfigTest, EnumsAndUnknownKeysSuggest) {
  EXPECT_EQ(ResolveErrors(WvwvSchema().schema(), "weighting: uniformm\n"),
            "test.yaml:1:12: error: weighting: unknown choice 'uniformm' (did you mean 'uniform'?); expected one of "
            "confidence, uniform\n");
  EXPECT_EQ(ResolveErrors(WvwvSchema().schema(), "weighting: [uniform]\n"),
            "test.yaml:1:12: error: weighting: expected one of confidence, uniform, got a sequence\n");
  EXPECT_EQ(ResolveErrors(WvwvSchema().schema(), "top_kk: 3\n"),
            "test.yaml:1:1: error: top_kk: unknown key 'top_kk' (did you mean 'top_k'?)\n");
  EXPECT_EQ(ResolveErrors(WvwvSchema().schema(), "zzzzzz: 3\n"),
            "test.yaml:1:1: error: zzzzzz: unknown key 'zzzzzz'; known keys: top_k, weighting\n");
  EXPECT_EQ(ResolveErrors(OptionsSchema<NoOptions>().schema(), "x: 3\n"),
            "test.yaml:1:1: error: x: unknown key 'x' (this takes no parameters)\n");
}

TEST_F(ConfigTest, ListsCheckEveryElement) {
  const auto schema = RefinerSchema();
  EXPECT_EQ(ResolveErrors(schema.schema(), "weights: [1, x, -2, {a: 1}]\n"),
            "test.yaml:1:14: error: weights[1]: expected a float, got 'x'\n"
            "test.yaml:1:17: error: weights[2]: -2 is out of range: expected a value >= 0\n"
            "test.yaml:1:21: error: weights[3]: expected a float, got a map\n");
  EXPECT_EQ(ResolveErrors(schema.schema(), "weights: 0.5\n"),
            "test.yaml:1:10: error: weights: expected a list of float, got the float 0.5\n");
  const ConfigNode resolved = ResolveOk(schema.schema(), "weights: [2, 0.25]\n");
  EXPECT_EQ(schema.Read(resolved).weights, (std::vector<double>{2.0, 0.25}));
  EXPECT_EQ(schema.Read(ResolveOk(schema.schema(), "weights: []\n")).weights, std::vector<double>{});
}

TEST_F(ConfigTest, StringsAreKeptAsWritten) {
  OptionsSchema<ObjectsOptions> schema;
  schema.Add("models_dir", &ObjectsOptions::models_dir);
  const ConfigNode resolved = ResolveOk(schema.schema(), "models_dir: 0012\n");
  EXPECT_EQ(schema.Read(resolved).models_dir, "0012");
  EXPECT_EQ(ResolveErrors(schema.schema(), "models_dir: {a: 1}\n"),
            "test.yaml:1:13: error: models_dir: expected a string, got a map\n");
}

TEST_F(ConfigTest, UnknownKeysAreKeptWhenAllowed) {
  ParamSchema schema;
  ParamSpec spec;
  spec.name = "known";
  spec.type = ParamType::kInt;
  spec.default_value = ConfigNode::Scalar("1");
  schema.Add(spec);
  schema.allow_unknown_keys = true;
  Diagnostics d;
  const ConfigNode resolved = schema.Resolve(Parse("extra: [1, 2]\nknown: 5\n"), "free", nullptr, d);
  EXPECT_TRUE(d.empty()) << d.ToString();
  EXPECT_EQ(resolved.Keys(), (std::vector<std::string>{"known", "extra"}));
}

// --- Resolve: maps, required keys, nested schemas ----------------------------------------------

TEST_F(ConfigTest, MissingRequiredKeysAndNonMaps) {
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), "solver: solver/kabsch\npreprocess: 5\nobjects: [dataset]\n"),
            "test.yaml:2:13: error: preprocess: expected a map, got the int 5\n"
            "test.yaml:3:10: error: objects: expected a map, got a sequence\n"
            "test.yaml:1:1: error: predictor: missing required key 'predictor'\n"
            "test.yaml:1:1: error: voter: missing required key 'voter'\n");
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), "voter:\npredictor: ~\n"),
            "test.yaml:2:12: error: predictor: required key 'predictor' has no value\n"
            "test.yaml:2:1: error: voter: required key 'voter' has no value\n");
  Diagnostics d;
  pipeline_.schema().Resolve(ConfigNode::Scalar("x", {"test.yaml", 1, 1}), "", &registry_, d);
  EXPECT_EQ(d.ToString(), "test.yaml:1:1: error: expected a map, got 'x'\n");
}

TEST_F(ConfigTest, AllErrorsOfAFileAreReportedTogether) {
  const std::string text =
      "posevote: 2\n"
      "preprocess: {num_points: 0.5, fill_holes: perhaps, normal: reference}\n"
      "predictor: predictor/learnd\n"
      "voter: {type: voter/wvwv, params: {top_k: 0}}\n"
      "refiner: {type: refiner/ceres, params: {loss: hubr}}\n";
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), text),
            "test.yaml:1:11: error: posevote: 2 is out of range: expected a value in [1, 1]\n"
            "test.yaml:2:26: error: preprocess.num_points: expected an int, got the float 0.5\n"
            "test.yaml:2:43: error: preprocess.fill_holes: expected a bool (true or false), got 'perhaps'\n"
            "test.yaml:2:52: error: preprocess.normal: unknown key 'normal' (did you mean 'normals'?)\n"
            "test.yaml:3:12: error: predictor.type: unknown plugin 'predictor/learnd' (did you mean "
            "'predictor/learned'?); known predictor plugins: predictor/learned\n"
            "test.yaml:4:43: error: voter.params.top_k: 0 is out of range: expected a value in [1, 1000]\n"
            "test.yaml:5:47: error: refiner.params.loss: unknown choice 'hubr' (did you mean 'huber'?); expected one "
            "of huber, cauchy, none\n");
}

TEST_F(ConfigTest, ResolvedTreeReadsIntoOptions) {
  const ConfigNode resolved = ResolveOk(pipeline_.schema(), PipelineText());
  EXPECT_EQ(resolved.Keys(), (std::vector<std::string>{"posevote", "plugin_path", "objects", "preprocess", "predictor",
                                                       "voter", "solver", "refiner"}));
  const PipelineOptions options = pipeline_.Read(resolved);
  EXPECT_EQ(options.objects.from, "dataset");
  EXPECT_EQ(options.objects.models_dir, "");
  EXPECT_EQ(options.preprocess.num_points, 12800);
  EXPECT_EQ(options.preprocess.normals, "reference");
  EXPECT_EQ(options.voter.type, "voter/wvwv");
  EXPECT_EQ(options.voter.params.Find("top_k")->scalar(), "80");
  EXPECT_EQ(options.voter.params.Find("weighting")->scalar(), "confidence");
  EXPECT_EQ(options.solver.type, "solver/kabsch");
  EXPECT_EQ(options.refiner.params.Find("scale_m")->scalar(), "0.005");
  EXPECT_EQ(options.predictor.type, "predictor/learned");

  // The predictor's params are resolved recursively, component lists with their item keys.
  const LearnedOptions learned = LearnedSchema().Read(options.predictor.params);
  EXPECT_EQ(learned.weights, "models/dftr-synth-tiny.pt");
  ASSERT_EQ(learned.fusion.size(), 2u);
  EXPECT_EQ(learned.fusion[0].type, "fusion/dftr");
  EXPECT_EQ(learned.fusion[0].extra.Find("at")->scalar(), "ds3");
  EXPECT_EQ(learned.fusion[1].params.Find("dim")->scalar(), "512");
  EXPECT_EQ(learned.final_fusion.type, "fusion/densefusion");
  EXPECT_TRUE(learned.final_fusion.params.is_map());
  EXPECT_EQ(learned.point_backbone.params.Find("width")->scalar(), "1.0");  // default filled
  EXPECT_EQ(learned.point_backbone.params.Find("neighbours")->scalar(), "16");

  // The registry builds plugins from the resolved params.
  auto voter = registry_.CreatePlugin(options.voter.type, options.voter.params);
  ASSERT_TRUE(voter.ok()) << voter.status().ToString();
  auto* wvwv = dynamic_cast<TestPlugin<WvwvOptions>*>(voter.value().get());
  ASSERT_NE(wvwv, nullptr);
  EXPECT_EQ(wvwv->options.top_k, 80);
  EXPECT_EQ(wvwv->key(), "voter/wvwv");
}

TEST_F(ConfigTest, ResolveKeepsWrittenMarksAndMarksDefaultsWithTheirMap) {
  const ConfigNode resolved = ResolveOk(pipeline_.schema(),
                                        "predictor: {type: predictor/learned, params: {weights: w.pt, rgb_backbone: "
                                        "backbone/randla, point_backbone: backbone/randla}}\n"
                                        "voter:\n  type: voter/wvwv\n  params:\n    top_k: 5\n");
  const ConfigNode& voter = *resolved.Find("voter");
  EXPECT_EQ(voter.mark().ToString(), "test.yaml:3:3");
  EXPECT_EQ(voter.Find("type")->mark().ToString(), "test.yaml:3:9");
  EXPECT_EQ(voter.Find("params")->Find("top_k")->mark().ToString(), "test.yaml:5:12");
  EXPECT_EQ(voter.Find("params")->Find("weighting")->mark().ToString(), "test.yaml:5:5");
  EXPECT_EQ(resolved.Find("preprocess")->Find("num_points")->mark().ToString(), "test.yaml:1:1");
  // An absent component with a default is resolved through the registry, at the root map's mark.
  const ConfigNode& solver = *resolved.Find("solver");
  EXPECT_EQ(EmitYamlInline(solver), "{type: solver/kabsch, params: {}}");
  EXPECT_EQ(solver.mark().ToString(), "test.yaml:1:1");
  EXPECT_TRUE(resolved.Find("refiner")->is_null());
  // A bare-name component resolves to the map form.
  const ConfigNode& backbone = *resolved.Find("predictor")->Find("params")->Find("rgb_backbone");
  EXPECT_EQ(EmitYamlInline(backbone), "{type: backbone/randla, params: {width: 1.0, neighbours: 16}}");
  EXPECT_EQ(backbone.Find("type")->mark().ToString(), "test.yaml:1:76");
}

// --- Resolve: components ---------------------------------------------------------------------

TEST_F(ConfigTest, ComponentErrors) {
  const std::string predictor =
      "predictor: {type: predictor/learned, params: {weights: w.pt, rgb_backbone: backbone/randla, point_backbone: "
      "backbone/randla}}\n";
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), predictor + "voter: {type: voter/wvvw}\n"),
            "test.yaml:2:15: error: voter.type: unknown plugin 'voter/wvvw' (did you mean 'voter/wvwv'?); known voter "
            "plugins: voter/meanshift, voter/wvwv\n");
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), predictor + "voter: solver/kabsch\n"),
            "test.yaml:2:8: error: voter.type: 'solver/kabsch' is not a voter plugin; known voter plugins: "
            "voter/meanshift, voter/wvwv\n");
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), predictor + "voter: {type: voter/wvwv, parms: {top_k: 3}}\n"),
            "test.yaml:2:27: error: voter.parms: unknown key 'parms' (did you mean 'params'?); a component takes only "
            "type, params\n");
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), predictor + "voter: {params: {top_k: 3}}\n"),
            "test.yaml:2:8: error: voter.type: missing required key 'type' (the plugin name, voter/...)\n");
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), predictor + "voter: {type: [voter/wvwv]}\n"),
            "test.yaml:2:15: error: voter.type: expected a plugin name (voter/...), got a sequence\n");
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), predictor + "voter: [voter/wvwv]\n"),
            "test.yaml:2:8: error: voter: expected a voter plugin name or a map {type: voter/..., params: {...}}, got "
            "a sequence\n");
  EXPECT_EQ(ResolveErrors(pipeline_.schema(), predictor + "voter: {type: voter/wvwv, params: [1]}\n"),
            "test.yaml:2:35: error: voter.params: expected a map, got a sequence\n");
}

TEST_F(ConfigTest, ComponentListItemsCarryTheirItemKeys) {
  const auto learned = LearnedSchema();
  const std::string backbones = "rgb_backbone: backbone/randla\npoint_backbone: backbone/randla\nweights: w.pt\n";
  EXPECT_EQ(ResolveErrors(learned.schema(), backbones + "fusion:\n"
                                                        "  - {at: ds3, type: fusion/dftr, params: {dim: 0}}\n"
                                                        "  - {type: fusion/dftr}\n"
                                                        "  - {at: up9, type: fusion/dftr}\n"
                                                        "  - {att: up0, type: fusion/dftr}\n"
                                                        "  - fusion/densefusion\n"
                                                        "  - {at: ds1, type: voter/wvwv}\n"),
            "test.yaml:5:48: error: fusion[0].params.dim: 0 is out of range: expected a value >= 1\n"
            "test.yaml:6:5: error: fusion[1].at: missing required key 'at'\n"
            "test.yaml:7:10: error: fusion[2].at: unknown choice 'up9' (did you mean 'up0'?); expected one of ds0, "
            "ds1, ds2, ds3, up0, up1, up2, up3\n"
            "test.yaml:8:6: error: fusion[3].att: unknown key 'att' (did you mean 'at'?); a component takes only type, "
            "params, at\n"
            "test.yaml:8:5: error: fusion[3].at: missing required key 'at'\n"
            "test.yaml:9:5: error: fusion[4].at: missing required key 'at'\n"
            "test.yaml:10:21: error: fusion[5].type: 'voter/wvwv' is not a fusion plugin; known fusion plugins: "
            "fusion/densefusion, fusion/dftr\n");
  EXPECT_EQ(ResolveErrors(learned.schema(), backbones + "fusion: fusion/dftr\n"),
            "test.yaml:4:9: error: fusion: expected a list of fusion components, got 'fusion/dftr'\n");
  const ConfigNode resolved = ResolveOk(learned.schema(), backbones + "fusion: [{type: fusion/dftr, at: up1}]\n");
  EXPECT_EQ(EmitYamlInline(*resolved.Find("fusion")),
            "[{type: fusion/dftr, params: {dim: 512, heads: 2, layers: 1}, at: up1}]");  // item keys last
}

TEST_F(ConfigTest, ComponentWithoutResolverIsAnErrorNotACrash) {
  Diagnostics d;
  pipeline_.schema().Resolve(Parse("voter: voter/wvwv\npredictor: predictor/learned\n"), "", nullptr, d);
  EXPECT_EQ(d.ToString(),
            "test.yaml:1:8: error: voter.type: cannot resolve 'voter/wvwv': no plugin registry was given\n"
            "test.yaml:2:12: error: predictor.type: cannot resolve 'predictor/learned': no plugin registry was given\n"
            "test.yaml:1:1: error: solver.type: cannot resolve 'solver/kabsch': no plugin registry was given\n");
}

TEST_F(ConfigTest, ReadAfterErrorsKeepsTheDefaults) {
  Diagnostics d;
  const auto schema = MeanShiftSchema();
  const ConfigNode resolved = schema.schema().Resolve(Parse("bandwidth_m: wide\nmax_iterations: 7\n"), "", nullptr, d);
  EXPECT_EQ(d.num_errors(), 1u);
  EXPECT_TRUE(resolved.Find("bandwidth_m")->is_null());
  EXPECT_EQ(schema.Read(resolved).bandwidth_m, 0.04);
  EXPECT_EQ(schema.Read(resolved).max_iterations, 7);
}

TEST_F(ConfigTest, PathPrefixIsPrepended) {
  Diagnostics d;
  WvwvSchema().schema().Resolve(Parse("top_k: x\n"), "voter.params", &registry_, d);
  EXPECT_EQ(d.ToString(), "test.yaml:1:8: error: voter.params.top_k: expected an int, got 'x'\n");
}

// --- Describe --------------------------------------------------------------------------------

TEST_F(ConfigTest, DescribeIsAnAlignedTable) {
  EXPECT_EQ(MeanShiftSchema().schema().Describe(2),
            "  bandwidth_m     float  0.04  >= 1e-06 m  Gaussian kernel bandwidth h\n"
            "  max_iterations  int    300   >= 1        iteration cap\n");
  EXPECT_EQ(WvwvSchema().schema().Describe(),
            "top_k      int                       80          [1, 1000]  points kept per keypoint\n"
            "weighting  enum(confidence|uniform)  confidence             vote weights\n");
  EXPECT_EQ(OptionsSchema<NoOptions>().schema().Describe(4), "    (no parameters)\n");
  OptionsSchema<MeanShiftOptions> unit_only;
  unit_only.Add("bandwidth_m", &MeanShiftOptions::bandwidth_m).Unit("m");
  EXPECT_EQ(unit_only.schema().Describe(), "bandwidth_m  float  0.04  m\n");
  // Nested maps and component list item keys are listed under their parent, two spaces in.
  EXPECT_EQ(pipeline_.schema().Describe(),
            "posevote      int                            1              [1, 1]  config format version\n"
            "plugin_path   list of string                 []                     extra plugin folders\n"
            "objects       map\n"
            "  from        enum(dataset|models)           dataset                where object models come from\n"
            "  models_dir  string                         \"\"                     models folder when from: models\n"
            "preprocess    map\n"
            "  num_points  int                            12800          >= 1    points sampled per crop\n"
            "  fill_holes  bool                           false\n"
            "  normals     enum(reference|estimate|none)  reference\n"
            "predictor     component(predictor)           required\n"
            "voter         component(voter)               required\n"
            "solver        component(solver)              solver/kabsch\n"
            "refiner       component(refiner)             -\n");
  const std::string learned = LearnedSchema().schema().Describe();
  EXPECT_NE(learned.find("\nfusion          list of component(fusion)              []\n"
                         "  at            enum(ds0|ds1|ds2|ds3|up0|up1|up2|up3)  required\n"),
            std::string::npos)
      << learned;
}

// --- Emit ------------------------------------------------------------------------------------

TEST_F(ConfigTest, EmitWritesBlockStyle) {
  const ConfigNode root = Parse(
      "a: 1\nlist: [1, 2.5, x]\nempty_list: []\nempty_map: {}\nnothing: ~\n"
      "nested: {b: {c: true}}\nitems: [{x: 1, y: [1, 2]}, {z: {w: 1}}, [a, b], [], [[1]]]\n");
  EXPECT_EQ(EmitYaml(root),
            "a: 1\n"
            "list: [1, 2.5, x]\n"
            "empty_list: []\n"
            "empty_map: {}\n"
            "nothing: null\n"
            "nested:\n"
            "  b:\n"
            "    c: true\n"
            "items:\n"
            "  - x: 1\n"
            "    y: [1, 2]\n"
            "  - z:\n"
            "      w: 1\n"
            "  - [a, b]\n"
            "  - []\n"
            "  - - [1]\n");
  EXPECT_TRUE(SameTree(Parse(EmitYaml(root)), root));
  EXPECT_EQ(EmitYaml(ConfigNode::Scalar("x")), "x\n");
  EXPECT_EQ(EmitYaml(ConfigNode::Map()), "{}\n");
}

TEST_F(ConfigTest, EmitQuotesWhatWouldReadDifferently) {
  const ConfigNode root = Parse(
      "int: \"1\"\nfloat: '2.5'\nbool: \"true\"\nnull_word: \"null\"\ntilde: \"~\"\nempty: \"\"\nlead: \" x\"\n"
      "colon: \"a: b\"\nhash: \"#x\"\nflow: [\"a, b\", \"c]\", \"x:y\", plain]\nnewline: \"a\\nb\\\\\"\nplain: "
      "\"voter/wvwv\"\n"
      "dash: \"- x\"\nneg: -1\nhex: \"0x1F\"\n\"1\": key\n\"key: colon\": x\n\"~\": tilde key\n"
      "ctrl: \"\\x01\"\n");
  const std::string text = EmitYaml(root);
  EXPECT_EQ(text,
            "int: \"1\"\nfloat: \"2.5\"\nbool: \"true\"\nnull_word: \"null\"\ntilde: \"~\"\nempty: \"\"\nlead: \" x\"\n"
            "colon: \"a: b\"\nhash: \"#x\"\nflow: [\"a, b\", \"c]\", \"x:y\", plain]\nnewline: \"a\\nb\\\\\"\n"
            "plain: voter/wvwv\ndash: \"- x\"\nneg: -1\nhex: \"0x1F\"\n1: key\n\"key: colon\": x\n\"~\": tilde key\n"
            "ctrl: \"\\x01\"\n");
  const ConfigNode back = Parse(text);
  EXPECT_TRUE(SameTree(back, root));
  EXPECT_TRUE(back.Find("int")->quoted());
  EXPECT_EQ(back.Find("neg")->AsInt(), -1);
}

TEST_F(ConfigTest, EmitRoundTripsArbitraryStrings) {
  const std::string alphabet =
      "a1.-+:# ,[]{}'\"\\~?!&*|>%@`\n\t\r\x7f\xe2\x80\xa8"
      "e\xc3\xa9";
  std::mt19937 random(7);
  const auto text = [&] {
    std::string t(random() % 12, ' ');
    for (char& c : t) c = alphabet[random() % alphabet.size()];
    return t;
  };
  for (int trial = 0; trial < 300; ++trial) {
    ConfigNode root = ConfigNode::Map();
    for (int i = 0; i < 8; ++i) {
      ConfigNode value = ConfigNode::Scalar(text(), {}, random() % 2 == 0);
      if (i % 3 == 1) {
        ConfigNode list = ConfigNode::Sequence();
        list.Append(std::move(value));
        list.Append(ConfigNode::Scalar(text(), {}, random() % 2 == 0));
        value = std::move(list);
      } else if (i % 3 == 2) {
        ConfigNode map = ConfigNode::Map();
        map.Set(text(), std::move(value));
        value = std::move(map);
      }
      root.Set(text(), std::move(value));
    }
    const std::string emitted = EmitYaml(root);
    Diagnostics d;
    std::optional<ConfigNode> back = ParseYamlString(emitted, "emitted.yaml", d);
    ASSERT_TRUE(back.has_value()) << emitted << d.ToString();
    ASSERT_TRUE(SameTree(*back, root)) << emitted;
  }
}

TEST_F(ConfigTest, RoundTripOfAPipelineConfig) {
  const ConfigNode parsed = Parse(PipelineText());
  const std::string emitted = EmitYaml(parsed);
  EXPECT_TRUE(SameTree(Parse(emitted), parsed)) << emitted;
  // dump-config: the resolved tree round-trips and resolves to itself.
  const ConfigNode resolved = ResolveOk(pipeline_.schema(), PipelineText());
  const std::string dumped = EmitYaml(resolved);
  const ConfigNode reparsed = Parse(dumped);
  EXPECT_TRUE(SameTree(reparsed, resolved)) << dumped;
  EXPECT_TRUE(SameTree(ResolveOk(pipeline_.schema(), dumped), resolved));
  EXPECT_NE(dumped.find("\n    fusion:\n      - type: fusion/dftr\n        params:\n          dim: 2048\n"),
            std::string::npos)
      << dumped;
}

// --- Overrides -------------------------------------------------------------------------------

TEST_F(ConfigTest, OverridesSetValuesWithSetMarks) {
  ConfigNode root = Parse("voter: {type: voter/wvwv, params: {top_k: 80}}\n");
  Diagnostics d;
  EXPECT_TRUE(ApplyOverride(root, "voter.params.top_k=40", 1, d));
  EXPECT_TRUE(ApplyOverride(root, "refiner.params.scale_m=0.02", 2, d));
  EXPECT_TRUE(ApplyOverride(root, "list=[1, 2]", 3, d));
  EXPECT_TRUE(ApplyOverride(root, "name=\"007\"", 4, d));
  EXPECT_TRUE(ApplyOverride(root, "gone=", 5, d));
  EXPECT_TRUE(d.empty()) << d.ToString();
  EXPECT_EQ(root.Find("voter")->Find("params")->Find("top_k")->scalar(), "40");
  EXPECT_EQ(root.Find("voter")->Find("params")->Find("top_k")->mark().ToString(), "--set:1:20");
  const ConfigNode& refiner = *root.Find("refiner");
  EXPECT_EQ(refiner.mark().ToString(), "--set:2:1");
  EXPECT_EQ(refiner.Find("params")->mark().ToString(), "--set:2:9");
  EXPECT_EQ(refiner.Find("params")->Find("scale_m")->mark().ToString(), "--set:2:24");
  EXPECT_EQ(EmitYamlInline(*root.Find("list")), "[1, 2]");
  EXPECT_EQ(root.Find("list")->items()[1].mark().ToString(), "--set:3:10");
  EXPECT_TRUE(root.Find("name")->quoted());
  EXPECT_EQ(root.Find("name")->scalar(), "007");
  EXPECT_TRUE(root.Find("gone")->is_null());
  EXPECT_EQ(root.Find("gone")->mark().ToString(), "--set:5:6");

  Diagnostics null_root_d;
  ConfigNode null_root;
  EXPECT_TRUE(ApplyOverride(null_root, "a.b=1", 1, null_root_d));
  EXPECT_EQ(EmitYamlInline(null_root), "{a: {b: 1}}");
}

TEST_F(ConfigTest, OverrideErrorsAreValidatedAfterwards) {
  ConfigNode root = Parse(PipelineText());
  Diagnostics d;
  ASSERT_TRUE(ApplyOverride(root, "voter.params.top_k=0.5", 1, d));
  ASSERT_TRUE(ApplyOverride(root, "preprocess.normals=estimat", 2, d));
  pipeline_.schema().Resolve(root, "", &registry_, d);
  EXPECT_EQ(d.ToString(),
            "--set:2:20: error: preprocess.normals: unknown choice 'estimat' (did you mean 'estimate'?); expected one "
            "of reference, estimate, none\n"
            "--set:1:20: error: voter.params.top_k: expected an int, got the float 0.5\n");
}

TEST_F(ConfigTest, MalformedOverrides) {
  ConfigNode root = Parse("a: {b: 1, s: [1]}\n");
  const auto error = [&](const std::string& assignment) {
    Diagnostics d;
    EXPECT_FALSE(ApplyOverride(root, assignment, 3, d)) << assignment;
    return d.ToString();
  };
  EXPECT_EQ(error("a.b"),
            "--set:3:1: error: malformed override 'a.b': expected key=value, e.g. voter.params.top_k=40\n");
  EXPECT_EQ(error("=1"), "--set:3:1: error: malformed override '=1': the key before '=' is empty\n");
  EXPECT_EQ(error("a..b=1"), "--set:3:3: error: malformed override 'a..b=1': empty path segment in 'a..b'\n");
  EXPECT_EQ(error(".a=1"), "--set:3:1: error: malformed override '.a=1': empty path segment in '.a'\n");
  EXPECT_EQ(error("a.=1"), "--set:3:3: error: malformed override 'a.=1': empty path segment in 'a.'\n");
  EXPECT_EQ(error("a.b.c=1"),
            "--set:3:3: error: a.b: cannot set 'a.b.c': 'a.b' is a scalar (at test.yaml:1:8), not a map\n");
  EXPECT_EQ(error("a.s.x.y=1"),
            "--set:3:3: error: a.s: cannot set 'a.s.x.y': 'a.s' is a sequence (at test.yaml:1:14), not a map\n");
  EXPECT_EQ(error("a.b=[1,"), "--set:3:5: error: a.b: invalid YAML: end of sequence flow not found\n");
  EXPECT_EQ(error("a.b={x: 1, x: 2}"), "--set:3:12: error: a.b.x: duplicate key 'x' (first defined at --set:3:6)\n");
  ConfigNode bare = Parse("voter: voter/wvwv\n");
  Diagnostics bare_d;
  EXPECT_FALSE(ApplyOverride(bare, "voter.type.x=1", 1, bare_d));
  EXPECT_EQ(EmitYamlInline(bare), "{voter: voter/wvwv}");
  // Nothing was changed by the failed overrides.
  EXPECT_EQ(EmitYamlInline(root), "{a: {b: 1, s: [1]}}");
  ConfigNode scalar_root = ConfigNode::Scalar("x");
  Diagnostics d;
  EXPECT_FALSE(ApplyOverride(scalar_root, "a=1", 1, d));
  EXPECT_EQ(d.ToString(), "--set:1:1: error: a: cannot apply override: the config is a scalar, not a map\n");
}

TEST_F(ConfigTest, VoterSwapByOverrides) {
  ConfigNode root = Parse(PipelineText());
  Diagnostics d;
  ASSERT_TRUE(ApplyOverride(root, "voter.params.bandwidth_m=0.04", 1, d));
  ASSERT_TRUE(ApplyOverride(root, "voter.type=voter/meanshift", 2, d));
  EXPECT_FALSE(d.has_errors());
  EXPECT_EQ(d.ToString(),
            "--set:2:7: note: voter.params: dropped top_k (written for 'voter/wvwv'): the type is now "
            "'voter/meanshift'\n");
  const ConfigNode resolved = pipeline_.schema().Resolve(root, "", &registry_, d);
  EXPECT_FALSE(d.has_errors()) << d.ToString();
  const PipelineOptions options = pipeline_.Read(resolved);
  EXPECT_EQ(options.voter.type, "voter/meanshift");
  EXPECT_EQ(EmitYamlInline(options.voter.params), "{bandwidth_m: 0.04, max_iterations: 300}");

  // Replacing the whole component works as well.
  ConfigNode other = Parse(PipelineText());
  Diagnostics other_d;
  ASSERT_TRUE(ApplyOverride(other, "voter={type: voter/meanshift, params: {bandwidth_m: 0.02}}", 1, other_d));
  pipeline_.schema().Resolve(other, "", &registry_, other_d);
  EXPECT_TRUE(other_d.empty()) << other_d.ToString();
}

TEST_F(ConfigTest, OverridesReachIntoBareNameComponents) {
  ConfigNode root = Parse("voter: voter/wvwv\nsolver: solver/kabsch\n");
  Diagnostics d;
  ASSERT_TRUE(ApplyOverride(root, "voter.params.top_k=7", 1, d));
  ASSERT_TRUE(ApplyOverride(root, "solver.type=solver/umeyama", 2, d));
  EXPECT_TRUE(d.empty()) << d.ToString();
  EXPECT_EQ(EmitYamlInline(root), "{voter: {type: voter/wvwv, params: {top_k: 7}}, solver: {type: solver/umeyama}}");
}

// --- Robustness ------------------------------------------------------------------------------

// Parses, resolves, emits and overrides whatever `text` is; only diagnostics may come out.
void Exercise(const std::string& text, const ParamSchema& schema, const plugin::Registry& registry) {
  Diagnostics d;
  std::optional<ConfigNode> root = ParseYamlString(text, "fuzz.yaml", d);
  if (!root) {
    EXPECT_TRUE(d.has_errors()) << text;
    return;
  }
  const ConfigNode resolved = schema.Resolve(*root, "", &registry, d);
  Diagnostics emitted_d;
  std::optional<ConfigNode> back = ParseYamlString(EmitYaml(*root), "emitted.yaml", emitted_d);
  ASSERT_TRUE(back.has_value()) << EmitYaml(*root) << emitted_d.ToString();
  EXPECT_TRUE(SameTree(*back, *root)) << text;
  ApplyOverride(*root, "voter.params.top_k=3", 1, d);
  EmitYaml(resolved);
}

TEST_F(ConfigTest, TruncatedConfigsNeverCrash) {
  const std::string text = PipelineText();
  for (std::size_t n = 0; n <= text.size(); ++n) Exercise(text.substr(0, n), pipeline_.schema(), registry_);
}

TEST_F(ConfigTest, MangledConfigsNeverCrash) {
  const std::string text = PipelineText();
  const std::string specials = ":[]{}-&*!|>\"'#,\t\n ?%@`\\~";
  std::mt19937 random(20240611);
  for (std::size_t i = 0; i < text.size(); ++i) {
    std::string mangled = text;
    mangled[i] = specials[random() % specials.size()];
    Exercise(mangled, pipeline_.schema(), registry_);
  }
  for (int trial = 0; trial < 200; ++trial) {
    std::string bytes(1 + random() % 64, ' ');
    for (char& c : bytes) c = static_cast<char>(random() % 256);
    Exercise(bytes, pipeline_.schema(), registry_);
  }
  Exercise(std::string(5000, '['), pipeline_.schema(), registry_);
  Exercise(std::string(200, '[') + std::string(200, ']'), pipeline_.schema(), registry_);
  std::string dashes;
  for (int i = 0; i < 3000; ++i) dashes += "- ";
  Exercise(dashes + "x", pipeline_.schema(), registry_);
}

// --- Cross-field rules and typed enums --------------------------------------------------------

enum class Weighting { kUniform, kSpread };
struct RansacOptions {
  int hypotheses = 128;
  int min_inliers = 3;
  Weighting weighting = Weighting::kUniform;
};
OptionsSchema<RansacOptions> RansacSchema() {
  OptionsSchema<RansacOptions> s;
  s.Add("hypotheses", &RansacOptions::hypotheses).Min(1).Help("hypotheses per round");
  s.Add("min_inliers", &RansacOptions::min_inliers).Min(1).Help("votes a hypothesis needs");
  s.Add("weighting", &RansacOptions::weighting)
      .Choices({{"uniform", Weighting::kUniform}, {"spread", Weighting::kSpread}})
      .Help("vote weights");
  s.Rule("min_inliers <= hypotheses", {"min_inliers", "hypotheses"}, [](const RansacOptions& o) {
    return o.min_inliers <= o.hypotheses ? std::string()
                                         : "min_inliers (" + std::to_string(o.min_inliers) +
                                               ") must not exceed hypotheses (" + std::to_string(o.hypotheses) + ")";
  });
  return s;
}

struct RuleTestConfig {
  ComponentConfig voter;
};

class RuleTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(registry_.Add(plugin::MakePluginInfo<TestPlugin<RansacOptions>, RansacOptions>(
                                  "voter/ransac", "test plugin", RansacSchema()))
                    .ok());
    config_.Add("voter", &RuleTestConfig::voter).Kind("voter").Required();
  }
  ConfigNode Parse(const std::string& text) {
    Diagnostics d;
    std::optional<ConfigNode> node = ParseYamlString(text, "test.yaml", d);
    EXPECT_TRUE(node.has_value() && d.empty()) << d.ToString();
    return node ? *node : ConfigNode::Null();
  }
  std::string ResolveErrors(const ConfigNode& root) const {
    Diagnostics d;
    config_.schema().Resolve(root, "", &registry_, d);
    return d.ToString();
  }
  plugin::Registry registry_;
  OptionsSchema<RuleTestConfig> config_;
};

// A cross-field rule is written once, in the schema, and refuses the same params with the same
// message from a file, from --set, when the plugin is made through the registry, and for an
// Options struct built in code; each at its own FILE:LINE:COL (the first param the rule names).
TEST_F(RuleTest, CrossFieldRuleRefusesAlikeFromYamlSetAndCreation) {
  const std::string message = "min_inliers (5) must not exceed hypotheses (4)";
  const ConfigNode file = Parse("voter:\n  type: voter/ransac\n  params: {hypotheses: 4, min_inliers: 5}\n");
  EXPECT_EQ(ResolveErrors(file), "test.yaml:3:40: error: voter.params.min_inliers: " + message + "\n");

  ConfigNode set = Parse("voter:\n  type: voter/ransac\n  params: {hypotheses: 4}\n");
  Diagnostics d;
  ASSERT_TRUE(ApplyOverride(set, "voter.params.min_inliers=5", 1, d));
  EXPECT_EQ(ResolveErrors(set), "--set:1:26: error: voter.params.min_inliers: " + message + "\n");

  // Creation through the registry from the written params (never resolved by the caller).
  const ConfigNode& params = *file.Find("voter")->Find("params");
  auto created = registry_.CreatePlugin("voter/ransac", params, "voter.params");
  ASSERT_FALSE(created.ok());
  EXPECT_EQ(created.status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(created.status().message(),
            "creating 'voter/ransac': test.yaml:3:40: error: voter.params.min_inliers: " + message);
  // Without a path the registry names the plugin key.
  EXPECT_EQ(registry_.CreatePlugin("voter/ransac", params).status().message(),
            "creating 'voter/ransac': test.yaml:3:40: error: voter/ransac.min_inliers: " + message);
  // The params that pass create the plugin, defaults filled.
  ASSERT_TRUE(registry_.CreatePlugin("voter/ransac", Parse("min_inliers: 4\nhypotheses: 4\n")).ok());

  // A struct built in code: the same check, no file to point at.
  RansacOptions options;
  options.hypotheses = 4;
  options.min_inliers = 5;
  EXPECT_EQ(RansacSchema().Validate(options, "voter/ransac").message(), "voter/ransac.min_inliers: " + message);
  options.min_inliers = 4;
  EXPECT_TRUE(RansacSchema().Validate(options, "voter/ransac").ok());
  // Rules run only on params that passed their own checks (no second error for the same value).
  EXPECT_EQ(ResolveErrors(Parse("voter:\n  type: voter/ransac\n  params: {hypotheses: 0, min_inliers: 5}\n")),
            "test.yaml:3:24: error: voter.params.hypotheses: 0 is out of range: expected a value >= 1\n");
  // `plugins --params` lists the rule, as a last row.
  const std::string described = RansacSchema().schema().Describe();
  const std::size_t last_row = described.rfind('\n', described.size() - 2) + 1;
  EXPECT_TRUE(described.compare(last_row, 5, "rule ") == 0 && described.ends_with(" min_inliers <= hypotheses\n"))
      << described;
}

// An enum option is typed in C++ and read, written, dumped and listed as its string.
TEST_F(RuleTest, TypedEnumReadsWritesAndListsAsItsString) {
  const OptionsSchema<RansacOptions> schema = RansacSchema();
  const ParamSpec* spec = schema.schema().Find("weighting");
  ASSERT_NE(spec, nullptr);
  EXPECT_EQ(spec->type, ParamType::kEnum);
  EXPECT_EQ(spec->choices, (std::vector<std::string>{"uniform", "spread"}));
  EXPECT_EQ(EmitYamlInline(spec->default_value), "uniform");
  EXPECT_NE(schema.schema().Describe().find("enum(uniform|spread)  uniform"), std::string::npos)
      << schema.schema().Describe();

  Diagnostics d;
  const ConfigNode resolved = schema.schema().Resolve(Parse("weighting: spread\n"), "voter.params", nullptr, d);
  ASSERT_TRUE(d.empty()) << d.ToString();
  const RansacOptions options = schema.Read(resolved);
  EXPECT_EQ(options.weighting, Weighting::kSpread);
  // dump-config writes the resolved node; the struct writes back to the same text.
  EXPECT_EQ(EmitYamlInline(resolved), "{hypotheses: 128, min_inliers: 3, weighting: spread}");
  EXPECT_EQ(EmitYamlInline(schema.Write(options)), EmitYamlInline(resolved));
  EXPECT_EQ(EmitYamlInline(schema.DefaultsNode()), "{hypotheses: 128, min_inliers: 3, weighting: uniform}");

  EXPECT_EQ(ResolveErrors(Parse("voter:\n  type: voter/ransac\n  params: {weighting: sprad}\n")),
            "test.yaml:3:23: error: voter.params.weighting: unknown choice 'sprad' (did you mean 'spread'?); "
            "expected one of uniform, spread\n");
  RansacOptions bad;
  bad.weighting = static_cast<Weighting>(7);
  EXPECT_EQ(schema.Validate(bad, "voter/ransac").message(),
            "voter/ransac.weighting: unknown choice '7'; expected one of uniform, spread");
}

// One function gives the defaults: OptionsSchema::DefaultsNode, and the params the capability
// rules read (ParamSchema::WithDefaults of a partial map).
TEST_F(RuleTest, DefaultsComeFromOneFunction) {
  const OptionsSchema<RansacOptions> options_schema = RansacSchema();
  const ParamSchema& schema = options_schema.schema();
  EXPECT_EQ(EmitYamlInline(schema.Defaults()), EmitYamlInline(options_schema.DefaultsNode()));
  EXPECT_EQ(EmitYamlInline(schema.WithDefaults(Parse("min_inliers: 7\n"))),
            "{min_inliers: 7, hypotheses: 128, weighting: uniform}");
  EXPECT_EQ(EmitYamlInline(schema.WithDefaults(ConfigNode::Null())), EmitYamlInline(schema.Defaults()));
}

}  // namespace
}  // namespace posevote::config
