// Manifests (plugin/manifest.h) and the loader's manifest-first path: SHA-256 against the
// standard's test vectors and sha256sum; every library of the build described by its manifest
// exactly as the library itself registers; a library described by LoadFolders is not opened
// until a plugin of it is created, and then only if it matches its manifest; a library whose
// constructor ends the process is listed without being run.
#include <dlfcn.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "posevote/pipeline/interfaces.h"
#include "posevote/plugin/loader.h"
#include "posevote/plugin/manifest.h"
#include "posevote/util/sha256.h"

namespace posevote::plugin {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::StartsWith;
using util::StatusCode;

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}
void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}
std::string Replace(std::string text, const std::string& from, const std::string& to) {
  const std::size_t at = text.find(from);
  PV_CHECK(at != std::string::npos);
  return text.replace(at, from.size(), to);
}

// True when the library at `path` is mapped into this process (RTLD_NOLOAD opens nothing).
bool IsOpen(const std::string& path) {
  void* handle = dlopen(fs::canonical(path).c_str(), RTLD_NOW | RTLD_NOLOAD);
  if (handle != nullptr) dlclose(handle);
  return handle != nullptr;
}

// What sha256sum (coreutils), an independent implementation, says of a file.
std::string Sha256sum(const std::string& path) {
  FILE* pipe = popen(("sha256sum '" + path + "'").c_str(), "r");
  if (pipe == nullptr) return "";
  std::array<char, 128> line{};
  std::string out = std::fgets(line.data(), line.size(), pipe) != nullptr ? line.data() : "";
  pclose(pipe);
  return out.substr(0, 64);
}

// A fresh folder (mkdtemp, mode 0700) with a copy of a fixture library (renamed `name`) and the
// manifest `manifest_text` beside it; removed with it.
class ManifestFolder {
 public:
  explicit ManifestFolder(const std::string& library_source, const std::string& name = "libposevote_alpha.so") {
    std::string pattern = (fs::temp_directory_path() / "posevote_manifest_test_XXXXXX").string();
    PV_CHECK(mkdtemp(pattern.data()) != nullptr);
    path_ = pattern;
    library_ = (path_ / name).string();
    fs::copy_file(library_source, library_);
    PV_CHECK(chmod(library_.c_str(), 0755) == 0);
  }
  ~ManifestFolder() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  ManifestFolder(const ManifestFolder&) = delete;
  ManifestFolder& operator=(const ManifestFolder&) = delete;

  // Writes alpha's manifest beside the copy, edited to name the copy and, by default, its hash.
  void WriteAlphaManifest(const std::string& sha256 = "") const {
    std::string text = ReadText(ManifestPathFor(POSEVOTE_FIXTURE_ALPHA));
    text = Replace(text, "library: libposevote_alpha.so", "library: " + fs::path(library_).filename().string());
    const std::string hash = sha256.empty() ? util::Sha256OfFile(library_).value() : sha256;
    text = Replace(text, util::Sha256OfFile(POSEVOTE_FIXTURE_ALPHA).value(), hash);
    WriteText(manifest(), text);
    PV_CHECK(chmod(manifest().c_str(), 0644) == 0);
  }
  std::string path() const { return path_.string(); }
  const std::string& library() const { return library_; }
  std::string manifest() const { return ManifestPathFor(library_); }

 private:
  fs::path path_;
  std::string library_;
};

TEST(Sha256Test, StandardTestVectors) {
  // FIPS 180-4 examples (NIST CSRC "SHA-256" example values) and the empty message.
  EXPECT_EQ(util::Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(util::Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(util::Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  util::Sha256 million;
  const std::string block(1000, 'a');
  for (int i = 0; i < 1000; ++i) million.Update(block);
  EXPECT_EQ(million.HexDigest(), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256Test, FilesHashAsSha256sumSays) {
  EXPECT_EQ(util::Sha256OfFile(POSEVOTE_FIXTURE_ALPHA).value(), Sha256sum(POSEVOTE_FIXTURE_ALPHA));
  EXPECT_EQ(util::Sha256OfFile("/nonexistent/file").status().code(), StatusCode::kIoError);
}

// Every library of the build has a manifest written by posevote_plugin_manifest, with the
// library's hash, and describes exactly what the library registers when opened.
TEST(ManifestTest, EveryBuildTreeLibraryIsDescribedByItsManifest) {
  const std::string dir = POSEVOTE_BUILD_PLUGIN_DIR;
  std::error_code error;
  if (!fs::is_directory(dir, error) || fs::is_empty(dir, error)) GTEST_SKIP() << "no plugin libraries in " << dir;
  int libraries = 0;
  for (const fs::directory_entry& entry : fs::directory_iterator(dir)) {
    const std::string path = entry.path().string();
    if (entry.path().extension() != ".so") continue;
    ++libraries;
    util::Result<Manifest> manifest = ReadManifest(ManifestPathFor(path));
    ASSERT_TRUE(manifest.ok()) << manifest.status().ToString();
    EXPECT_EQ(manifest->library, entry.path().filename().string());
    EXPECT_EQ(manifest->sha256, Sha256sum(path)) << path;
    Registry described;
    Registry opened;
    Loader loader;
    ASSERT_TRUE(loader.DescribeLibrary(path, described).ok());
    ASSERT_TRUE(loader.LoadLibrary(path, opened).ok());
    ASSERT_EQ(described.Keys(), opened.Keys()) << path;
    for (const PluginInfo* info : opened.List()) {
      const PluginInfo* from_manifest = described.Find(info->key);
      EXPECT_EQ(from_manifest->description, info->description) << info->key;
      EXPECT_EQ(from_manifest->schema->Describe(), info->schema->Describe()) << info->key;
      EXPECT_EQ(config::EmitYaml(SchemaToNode(*from_manifest->schema)), config::EmitYaml(SchemaToNode(*info->schema)))
          << info->key;
      // Every stage declares its capabilities (and a block may: fusion/ffb6d requires the
      // preprocess's fusion indices), and the manifest records them as registered.
      const bool stage = info->kind() == "predictor" || info->kind() == "voter" || info->kind() == "solver" ||
                         info->kind() == "refiner";
      if (stage) EXPECT_TRUE(info->capabilities.declared) << info->key;
      EXPECT_EQ(info->key == "fusion/ffb6d" || stage, info->capabilities.declared) << info->key;
      EXPECT_EQ(from_manifest->capabilities.declared, info->capabilities.declared) << info->key;
      EXPECT_EQ(config::EmitYaml(CapabilitiesToNode(from_manifest->capabilities)),
                config::EmitYaml(CapabilitiesToNode(info->capabilities)))
          << info->key;
      // Defaults filled from either schema are the same tree.
      util::Diagnostics a;
      util::Diagnostics b;
      EXPECT_EQ(config::EmitYaml(from_manifest->schema->Resolve(config::ConfigNode::Null(), info->key, &described, a)),
                config::EmitYaml(info->schema->Resolve(config::ConfigNode::Null(), info->key, &opened, b)))
          << info->key;
    }
  }
  EXPECT_GT(libraries, 0);
}

TEST(ManifestTest, ALibraryIsOpenedOnlyWhenAPluginOfItIsCreated) {
  const ManifestFolder folder(POSEVOTE_FIXTURE_ALPHA);
  folder.WriteAlphaManifest();
  Registry registry;
  Loader loader;
  const util::Status status = loader.LoadFolders({folder.path()}, registry);
  ASSERT_TRUE(status.ok()) << status.ToString();
  EXPECT_THAT(registry.Keys(), ElementsAre("voter/mean", "voter/median"));
  EXPECT_EQ(registry.Find("voter/mean")->library, folder.library());
  ASSERT_EQ(loader.libraries().size(), 1u);
  EXPECT_EQ(loader.libraries()[0].manifest, folder.manifest());
  EXPECT_EQ(loader.libraries()[0].family, "alpha");
  EXPECT_FALSE(IsOpen(folder.library()));

  config::ConfigNode params = config::ConfigNode::Map();
  params.Set("min_points", config::ConfigNode::Scalar("2"));
  auto voter = registry.Create<pipeline::Voter>("voter/mean", params);
  ASSERT_TRUE(voter.ok()) << voter.status().ToString();
  EXPECT_EQ((*voter)->key(), "voter/mean");
  EXPECT_TRUE(IsOpen(folder.library()));
  EXPECT_TRUE(registry.Create<pipeline::Voter>("voter/median", params).ok());
}

TEST(ManifestTest, ALibraryThatDoesNotMatchItsManifestIsNotOpened) {
  const ManifestFolder folder(POSEVOTE_FIXTURE_ALPHA);
  const std::string wrong(64, '0');
  folder.WriteAlphaManifest(wrong);
  Registry registry;
  Loader loader;
  ASSERT_TRUE(loader.LoadFolders({folder.path()}, registry).ok());
  auto voter = registry.Create<pipeline::Voter>("voter/mean", config::ConfigNode::Map());
  ASSERT_FALSE(voter.ok());
  EXPECT_EQ(voter.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(voter.status().message(),
            "creating 'voter/mean': plugin library '" + folder.library() + "': does not match its manifest '" +
                folder.manifest() + "': the file's sha256 is " + util::Sha256OfFile(folder.library()).value() +
                ", the manifest says " + wrong +
                " (the library was changed after its manifest was written); rebuild the library (its manifest is "
                "written with it) or set POSEVOTE_ALLOW_UNTRUSTED_PLUGINS=1 to load it anyway");
  EXPECT_FALSE(IsOpen(folder.library()));
  // The answer stays the same (the library is tried once).
  EXPECT_EQ(registry.Create<pipeline::Voter>("voter/median", config::ConfigNode::Map()).status().code(),
            StatusCode::kFailedPrecondition);

  Registry allowed_registry;
  Loader allowed(LoaderOptions{.allow_untrusted = true});
  ASSERT_TRUE(allowed.LoadFolders({folder.path()}, allowed_registry).ok());
  EXPECT_TRUE(allowed_registry.Create<pipeline::Voter>("voter/mean", config::ConfigNode::Map()).ok());
}

TEST(ManifestTest, AConstructorThatEndsTheProcessRunsOnlyWhenAPluginIsCreated) {
  const ManifestFolder folder(POSEVOTE_FIXTURE_EXIT42, "libposevote_exit42.so");
  folder.WriteAlphaManifest();
  Registry registry;
  Loader loader;
  ASSERT_TRUE(loader.LoadFolders({folder.path()}, registry).ok());
  EXPECT_THAT(registry.Keys(), ElementsAre("voter/mean", "voter/median"));
  util::Diagnostics diagnostics;
  EXPECT_NE(registry.FindSchema("voter", "voter/mean", {}, "voter", diagnostics), nullptr);
  EXPECT_FALSE(IsOpen(folder.library()));
  EXPECT_EXIT((void)registry.Create<pipeline::Voter>("voter/mean", config::ConfigNode::Map()),
              ::testing::ExitedWithCode(42), "");
}

TEST(ManifestTest, LibrariesWithoutAUsableManifestAreRefusedUnopened) {
  const ManifestFolder folder(POSEVOTE_FIXTURE_EXIT42, "libposevote_exit42.so");
  Registry registry;
  Loader loader;
  util::Status status = loader.LoadFolders({folder.path()}, registry);
  EXPECT_EQ(status.code(), StatusCode::kNotFound);
  EXPECT_THAT(status.message(), StartsWith("plugin library '" + folder.library() + "': no manifest '" +
                                           folder.manifest() + "' beside it"));

  // A manifest of another file, of another ABI, with a field missing, or writable by others.
  const std::string good = (folder.WriteAlphaManifest(), ReadText(folder.manifest()));
  const struct {
    std::string text;
    StatusCode code;
    std::string message;
  } cases[] = {
      {Replace(good, "library: libposevote_exit42.so", "library: libposevote_other.so"),
       StatusCode::kFailedPrecondition,
       "its manifest '" + folder.manifest() + "' describes 'libposevote_other.so', not 'libposevote_exit42.so'"},
      {Replace(good, "abi_version: 3", "abi_version: 999"), StatusCode::kAbiMismatch,
       "ABI mismatch (manifest '" + folder.manifest() + "'): abi_version 999 (library) vs " + std::to_string(POSEVOTE_PLUGIN_ABI_VERSION) + " (framework)"},
      {Replace(good, "type: int", "type: integer"), StatusCode::kParseError,
       "manifest '" + folder.manifest() + "': plugins.voter/mean.schema.params.min_points.type: unknown type 'integer'"},
      {Replace(good, "sha256: ", "sha: "), StatusCode::kParseError,
       "manifest '" + folder.manifest() + "': sha: unknown field"},
      {Replace(good, "provides:", "provide:"), StatusCode::kParseError,
       "manifest '" + folder.manifest() + "': plugins.voter/mean.capabilities.provide: unknown field"},
  };
  for (const auto& c : cases) {
    WriteText(folder.manifest(), c.text);
    Registry r;
    Loader l;
    status = l.LoadFolders({folder.path()}, r);
    EXPECT_EQ(status.code(), c.code) << c.message;
    EXPECT_THAT(status.message(), HasSubstr(c.message));
    EXPECT_EQ(r.size(), 0u);
  }
  WriteText(folder.manifest(), good);
  ASSERT_EQ(chmod(folder.manifest().c_str(), 0646), 0);
  Registry r;
  Loader l;
  status = l.LoadFolders({folder.path()}, r);
  EXPECT_EQ(status.message(), "plugin manifest '" + folder.manifest() +
                                  "': not trusted: writable by others (mode 0646); make it writable by its owner only "
                                  "(chmod go-w); set POSEVOTE_ALLOW_UNTRUSTED_PLUGINS=1 to load it anyway");
  EXPECT_FALSE(IsOpen(folder.library()));
}

// Capabilities as data: the fixed words, then each applying rule's; a path through a list looks
// at every element; booleans compare as YAML booleans; is_not applies to an absent param.
TEST(ManifestTest, CapabilityRulesFollowTheResolvedParams) {
  Capabilities c = Capabilities::Of({"offsets"}, {"labels"});
  c.ProvidesIf("center", "true", {"center"})
      .ProvidesUnless("head.params.confidence", "false", {"confidence"})
      .RequiresIf("fusion.type", "fusion/ffb6d", {"fusion_indices", "offsets"});
  const auto params = [](const std::string& yaml) {
    util::Diagnostics diagnostics;
    std::optional<config::ConfigNode> node = config::ParseYamlString(yaml, "params", diagnostics);
    PV_CHECK(node.has_value());
    return *node;
  };
  const config::ConfigNode none = params("{}");
  EXPECT_THAT(c.ProvidesFor(none), ElementsAre("labels", "confidence"));
  EXPECT_THAT(c.RequiresFor(none), ElementsAre("offsets"));
  const config::ConfigNode all = params(
      "{center: True, head: {params: {confidence: yes}}, fusion: [{type: fusion/dftr}, {type: fusion/ffb6d}]}");
  EXPECT_THAT(c.ProvidesFor(all), ElementsAre("labels", "center", "confidence"));
  EXPECT_THAT(c.RequiresFor(all), ElementsAre("offsets", "fusion_indices"));
  const config::ConfigNode off =
      params("{center: false, head: {params: {confidence: off}}, fusion: [{type: fusion/dftr}]}");
  EXPECT_THAT(c.ProvidesFor(off), ElementsAre("labels"));
  EXPECT_THAT(c.RequiresFor(off), ElementsAre("offsets"));

  // Written into a manifest and read back.
  Manifest manifest;
  manifest.library = "libposevote_x.so";
  manifest.sha256 = std::string(64, 'a');
  manifest.abi.family = "x";
  manifest.plugins.push_back({"head/y", "y", std::make_shared<config::ParamSchema>(), {}});  // sorted by key
  manifest.plugins.push_back({"voter/x", "x", std::make_shared<config::ParamSchema>(), c});
  const std::string text = EmitManifest(manifest);
  util::Result<Manifest> read = ParseManifest(text, "x");
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_EQ(EmitManifest(*read), text);
  ASSERT_EQ(read->plugins.size(), 2u);
  EXPECT_FALSE(read->plugins[0].capabilities.declared);  // head/y
  EXPECT_TRUE(read->plugins[1].capabilities.declared);
  EXPECT_THAT(read->plugins[1].capabilities.ProvidesFor(all), ElementsAre("labels", "center", "confidence"));
  EXPECT_THAT(read->plugins[1].capabilities.RequiresFor(all), ElementsAre("offsets", "fusion_indices"));

  // Malformed capabilities are parse errors naming the field.
  const std::string written =
      "posevote_plugin_manifest: 1\nlibrary: libposevote_x.so\nsha256: " + std::string(64, 'a') +
      "\nabi: {abi_version: 3, cxx11_abi: 1, sizeof_string: 32, sizeof_registry: 24, sizeof_plugin_info: 1, "
      "sizeof_config_node: 1, family: x}\nplugins:\n  voter/x:\n    schema: {}\n"
      "    capabilities: {requires: [offsets], provides: [keypoints], rules: [{param: a, is: '1', provides: [b]}]}\n";
  ASSERT_TRUE(ParseManifest(written, "x").ok()) << ParseManifest(written, "x").status().ToString();
  const struct {
    std::string from, to, message;
  } bad[] = {
      {"is: '1'", "is: '1', is_not: '2'", "plugins.voter/x.capabilities.rules[0]: expected exactly one of 'is' and 'is_not'"},
      {"provides: [keypoints]", "provides: keypoints", "plugins.voter/x.capabilities.provides: expected a list of capability words"},
      {"param: a, ", "", "plugins.voter/x.capabilities.rules[0].param: missing (expected a string)"},
      {"rules: [", "rule: [", "plugins.voter/x.capabilities.rule: unknown field"},
  };
  for (const auto& c : bad) {
    const util::Result<Manifest> parsed = ParseManifest(Replace(written, c.from, c.to), "x");
    EXPECT_EQ(parsed.status().code(), StatusCode::kParseError) << c.message;
    EXPECT_EQ(parsed.status().message(), "manifest 'x': " + c.message);
  }
}

TEST(ManifestTest, SchemasRoundTripEveryField) {
  const std::string text = ReadText(ManifestPathFor(POSEVOTE_FIXTURE_ALPHA));
  util::Result<Manifest> manifest = ParseManifest(text, "alpha");
  ASSERT_TRUE(manifest.ok()) << manifest.status().ToString();
  EXPECT_EQ(EmitManifest(*manifest), text);
  config::ParamSchema schema;
  config::ParamSpec spec;
  spec.name = "x";
  spec.type = config::ParamType::kEnum;
  spec.choices = {"a", "1"};
  spec.default_value = config::ConfigNode::Scalar("1", {}, true);
  spec.min = 0.1;
  spec.max = 1e300;
  spec.unit = "m";
  spec.help = "a: b # c";
  spec.component_kind = "voter";
  spec.is_int32 = true;
  auto nested = std::make_shared<config::ParamSchema>();
  nested->allow_unknown_keys = true;
  spec.nested = nested;
  schema.Add(spec);
  config::ParamSpec required;
  required.name = "y";
  required.required = true;
  schema.Add(required);
  const std::string emitted = config::EmitYaml(SchemaToNode(schema));
  util::Diagnostics diagnostics;
  auto node = config::ParseYamlString(emitted, "schema", diagnostics);
  ASSERT_TRUE(node.has_value());
  auto read = SchemaFromNode(*node, "schema");
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_EQ(config::EmitYaml(SchemaToNode(**read)), emitted);
  EXPECT_EQ((*read)->Describe(), schema.Describe());
  EXPECT_EQ(*(*read)->specs()[0].max, 1e300);
  EXPECT_TRUE((*read)->specs()[0].nested->allow_unknown_keys);
}

}  // namespace
}  // namespace posevote::plugin
