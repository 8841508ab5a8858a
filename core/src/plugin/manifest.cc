#include "posevote/plugin/manifest.h"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <utility>

#include "posevote/util/diagnostics.h"

namespace posevote::plugin {

namespace {

namespace fs = std::filesystem;
using config::ConfigNode;
using config::ParamSchema;
using config::ParamSpec;
using config::ParamType;

constexpr std::string_view kLibrarySuffix = ".so";
constexpr std::string_view kManifestSuffix = ".manifest.yaml";
constexpr std::uintmax_t kMaxManifestBytes = 16u << 20;
constexpr ParamType kAllTypes[] = {ParamType::kBool,      ParamType::kInt,       ParamType::kFloat,
                                   ParamType::kString,    ParamType::kEnum,      ParamType::kIntList,
                                   ParamType::kFloatList, ParamType::kStringList, ParamType::kMap,
                                   ParamType::kComponent, ParamType::kComponentList};

ConfigNode Text(const std::string& text) { return ConfigNode::Scalar(text, {}, /*quoted=*/true); }
ConfigNode Number(double value) { return config::detail::ToNode(value); }
ConfigNode Unsigned(std::uint32_t value) { return ConfigNode::Scalar(std::to_string(value)); }

// The reader: every lookup names where it is, so that an error says which field is wrong.
class Reader {
 public:
  explicit Reader(std::string source) : source_(std::move(source)) {}

  util::Status Error(const std::string& path, const std::string& what) const {
    return util::ParseError("manifest '" + source_ + "': " + (path.empty() ? "" : path + ": ") + what);
  }
  util::Result<const ConfigNode*> Map(const ConfigNode& parent, const std::string& key, const std::string& path,
                                      bool required = true) const {
    const ConfigNode* node = parent.Find(key);
    if (node == nullptr || node->is_null()) {
      if (!required) return static_cast<const ConfigNode*>(nullptr);
      return Error(config::ChildPath(path, key), "missing (expected a map)");
    }
    if (!node->is_map()) return Error(config::ChildPath(path, key), "expected a map");
    return node;
  }
  util::Result<std::string> String(const ConfigNode& parent, const std::string& key, const std::string& path,
                                   bool required = true) const {
    const ConfigNode* node = parent.Find(key);
    if (node == nullptr || node->is_null()) {
      if (!required) return std::string();
      return Error(config::ChildPath(path, key), "missing (expected a string)");
    }
    if (!node->is_scalar()) return Error(config::ChildPath(path, key), "expected a string");
    return node->scalar();
  }
  util::Result<std::uint32_t> Uint32(const ConfigNode& parent, const std::string& key, const std::string& path) const {
    const ConfigNode* node = parent.Find(key);
    const auto value = node != nullptr && node->is_scalar() ? node->AsInt() : std::nullopt;
    if (!value || *value < 0 || *value > std::numeric_limits<std::uint32_t>::max()) {
      return Error(config::ChildPath(path, key), "expected an unsigned 32-bit integer");
    }
    return static_cast<std::uint32_t>(*value);
  }
  util::Result<bool> Bool(const ConfigNode& parent, const std::string& key, const std::string& path) const {
    const ConfigNode* node = parent.Find(key);
    if (node == nullptr || node->is_null()) return false;
    const auto value = node->is_scalar() ? node->AsBool() : std::nullopt;
    if (!value) return Error(config::ChildPath(path, key), "expected true or false");
    return *value;
  }
  util::Result<std::optional<double>> OptionalNumber(const ConfigNode& parent, const std::string& key,
                                                     const std::string& path) const {
    const ConfigNode* node = parent.Find(key);
    if (node == nullptr || node->is_null()) return std::optional<double>();
    const auto value = node->is_scalar() ? node->AsFloat() : std::nullopt;
    if (!value) return Error(config::ChildPath(path, key), "expected a number");
    return std::optional<double>(*value);
  }
  // Keys other than `known` are errors: a manifest is written by a tool, so an unknown field is
  // a newer format or a typo, never something to skip.
  util::Status OnlyKeys(const ConfigNode& map, std::initializer_list<std::string_view> known,
                        const std::string& path) const {
    for (const config::ConfigEntry& entry : map.entries()) {
      if (std::find(known.begin(), known.end(), entry.key) == known.end()) {
        return Error(config::ChildPath(path, entry.key), "unknown field");
      }
    }
    return util::Status::Ok();
  }

 private:
  std::string source_;
};

ConfigNode WordsNode(const std::vector<std::string>& words) {
  ConfigNode out = ConfigNode::Sequence();
  for (const std::string& word : words) out.Append(Text(word));
  return out;
}

util::Result<std::vector<std::string>> ReadWords(const Reader& reader, const ConfigNode& parent, const std::string& key,
                                                 const std::string& path) {
  const ConfigNode* node = parent.Find(key);
  std::vector<std::string> words;
  if (node == nullptr || node->is_null()) return words;
  const std::string where = config::ChildPath(path, key);
  if (!node->is_sequence()) return reader.Error(where, "expected a list of capability words");
  for (const ConfigNode& item : node->items()) {
    if (!item.is_scalar() || item.scalar().empty()) {
      return reader.Error(where, "expected a list of capability words (non-empty strings)");
    }
    words.push_back(item.scalar());
  }
  return words;
}

util::Result<std::shared_ptr<const ParamSchema>> ReadSchema(const Reader& reader, const ConfigNode& node,
                                                            const std::string& path);

util::Result<ParamSpec> ReadSpec(const Reader& reader, const std::string& name, const ConfigNode& node,
                                 const std::string& path) {
  if (!node.is_map()) return reader.Error(path, "expected a map");
  PV_RETURN_IF_ERROR(reader.OnlyKeys(
      node, {"type", "default", "required", "min", "max", "unit", "help", "choices", "kind", "int32", "nested"}, path));
  ParamSpec spec;
  spec.name = name;
  auto type = reader.String(node, "type", path);
  if (!type.ok()) return type.status();
  const auto* known = std::find_if(std::begin(kAllTypes), std::end(kAllTypes),
                                   [&](ParamType t) { return config::ParamTypeName(t) == *type; });
  if (known == std::end(kAllTypes)) return reader.Error(config::ChildPath(path, "type"), "unknown type '" + *type + "'");
  spec.type = *known;
  if (const ConfigNode* value = node.Find("default")) spec.default_value = *value;
  auto required = reader.Bool(node, "required", path);
  if (!required.ok()) return required.status();
  spec.required = *required;
  auto min = reader.OptionalNumber(node, "min", path);
  if (!min.ok()) return min.status();
  spec.min = *min;
  auto max = reader.OptionalNumber(node, "max", path);
  if (!max.ok()) return max.status();
  spec.max = *max;
  auto unit = reader.String(node, "unit", path, /*required=*/false);
  if (!unit.ok()) return unit.status();
  spec.unit = *unit;
  auto help = reader.String(node, "help", path, /*required=*/false);
  if (!help.ok()) return help.status();
  spec.help = *help;
  if (const ConfigNode* choices = node.Find("choices"); choices != nullptr && !choices->is_null()) {
    if (!choices->is_sequence()) return reader.Error(config::ChildPath(path, "choices"), "expected a list of strings");
    for (const ConfigNode& choice : choices->items()) {
      if (!choice.is_scalar()) return reader.Error(config::ChildPath(path, "choices"), "expected a list of strings");
      spec.choices.push_back(choice.scalar());
    }
  }
  auto kind = reader.String(node, "kind", path, /*required=*/false);
  if (!kind.ok()) return kind.status();
  spec.component_kind = *kind;
  auto int32 = reader.Bool(node, "int32", path);
  if (!int32.ok()) return int32.status();
  spec.is_int32 = *int32;
  if (const ConfigNode* nested = node.Find("nested"); nested != nullptr && !nested->is_null()) {
    auto schema = ReadSchema(reader, *nested, config::ChildPath(path, "nested"));
    if (!schema.ok()) return schema.status();
    spec.nested = std::move(schema).value();
  }
  return spec;
}

util::Result<std::shared_ptr<const ParamSchema>> ReadSchema(const Reader& reader, const ConfigNode& node,
                                                            const std::string& path) {
  if (!node.is_map()) return reader.Error(path, "expected a map");
  PV_RETURN_IF_ERROR(reader.OnlyKeys(node, {"params", "allow_unknown_keys", "rules"}, path));
  auto schema = std::make_shared<ParamSchema>();
  auto allow = reader.Bool(node, "allow_unknown_keys", path);
  if (!allow.ok()) return allow.status();
  schema->allow_unknown_keys = *allow;
  auto params = reader.Map(node, "params", path, /*required=*/false);
  if (!params.ok()) return params.status();
  if (*params != nullptr) {
    const std::string params_path = config::ChildPath(path, "params");
    // Map keys are unique (the YAML reader refuses duplicates), so Add never sees one twice.
    for (const config::ConfigEntry& entry : (*params)->entries()) {
      auto spec = ReadSpec(reader, entry.key, entry.value, config::ChildPath(params_path, entry.key));
      if (!spec.ok()) return spec.status();
      schema->Add(std::move(spec).value());
    }
  }
  // Cross-field rules are code: a manifest records what each says and the params it reads
  // (listed by `plugins --params`); the library checks them when it makes the plugin.
  if (const ConfigNode* rules = node.Find("rules"); rules != nullptr && !rules->is_null()) {
    const std::string rules_path = config::ChildPath(path, "rules");
    if (!rules->is_sequence()) return reader.Error(rules_path, "expected a list of {description, params}");
    for (std::size_t i = 0; i < rules->items().size(); ++i) {
      const ConfigNode& item = rules->items()[i];
      const std::string item_path = config::ItemPath(rules_path, i);
      if (!item.is_map()) return reader.Error(item_path, "expected a map {description, params}");
      PV_RETURN_IF_ERROR(reader.OnlyKeys(item, {"description", "params"}, item_path));
      auto description = reader.String(item, "description", item_path);
      if (!description.ok()) return description.status();
      auto rule_params = ReadWords(reader, item, "params", item_path);
      if (!rule_params.ok()) return rule_params.status();
      for (const std::string& name : *rule_params) {
        if (schema->Find(name) == nullptr) {
          return reader.Error(config::ChildPath(item_path, "params"), "'" + name + "' is not a param of this schema");
        }
      }
      if (rule_params->empty()) return reader.Error(config::ChildPath(item_path, "params"), "names no params");
      schema->AddRule({std::move(description).value(), std::move(rule_params).value(), nullptr});
    }
  }
  return std::shared_ptr<const ParamSchema>(std::move(schema));
}

}  // namespace

ManifestAbi ManifestAbi::From(const PosevotePluginAbi& abi) {
  ManifestAbi out;
  out.abi_version = abi.abi_version;
  out.cxx11_abi = abi.cxx11_abi;
  out.sizeof_string = abi.sizeof_string;
  out.sizeof_registry = abi.sizeof_registry;
  out.sizeof_plugin_info = abi.sizeof_plugin_info;
  out.sizeof_config_node = abi.sizeof_config_node;
  out.compiler = abi.compiler != nullptr ? abi.compiler : "";
  out.family = abi.family != nullptr ? abi.family : "";
  return out;
}

PosevotePluginAbi ManifestAbi::View() const {
  return {abi_version,        cxx11_abi,        sizeof_string, sizeof_registry, sizeof_plugin_info,
          sizeof_config_node, compiler.c_str(), family.c_str()};
}

std::string ManifestPathFor(const std::string& library_path) {
  std::string_view base = library_path;
  if (base.ends_with(kLibrarySuffix)) base.remove_suffix(kLibrarySuffix.size());
  return std::string(base) + std::string(kManifestSuffix);
}

ConfigNode SchemaToNode(const ParamSchema& schema) {
  ConfigNode out = ConfigNode::Map();
  ConfigNode params = ConfigNode::Map();
  for (const ParamSpec& spec : schema.specs()) {
    ConfigNode p = ConfigNode::Map();
    p.Set("type", ConfigNode::Scalar(std::string(config::ParamTypeName(spec.type))));
    if (!spec.default_value.is_null()) p.Set("default", spec.default_value);
    if (spec.required) p.Set("required", ConfigNode::Scalar("true"));
    if (spec.min) p.Set("min", Number(*spec.min));
    if (spec.max) p.Set("max", Number(*spec.max));
    if (!spec.unit.empty()) p.Set("unit", Text(spec.unit));
    if (!spec.help.empty()) p.Set("help", Text(spec.help));
    if (!spec.choices.empty()) {
      ConfigNode choices = ConfigNode::Sequence();
      for (const std::string& choice : spec.choices) choices.Append(Text(choice));
      p.Set("choices", std::move(choices));
    }
    if (!spec.component_kind.empty()) p.Set("kind", Text(spec.component_kind));
    if (spec.is_int32) p.Set("int32", ConfigNode::Scalar("true"));
    if (spec.nested) p.Set("nested", SchemaToNode(*spec.nested));
    params.Set(spec.name, std::move(p));
  }
  if (!schema.specs().empty()) out.Set("params", std::move(params));
  if (schema.allow_unknown_keys) out.Set("allow_unknown_keys", ConfigNode::Scalar("true"));
  if (!schema.rules().empty()) {
    ConfigNode rules = ConfigNode::Sequence();
    for (const config::ParamRule& rule : schema.rules()) {
      ConfigNode r = ConfigNode::Map();
      r.Set("description", Text(rule.description));
      r.Set("params", WordsNode(rule.params));
      rules.Append(std::move(r));
    }
    out.Set("rules", std::move(rules));
  }
  return out;
}

namespace {


// The `provides` and `requires` lists of `node` (each may be absent).
util::Status ReadProvidesRequires(const Reader& reader, const ConfigNode& node, const std::string& path,
                                  std::vector<std::string>& provides, std::vector<std::string>& requires_words) {
  for (auto [key, out] : {std::pair{"provides", &provides}, std::pair{"requires", &requires_words}}) {
    auto words = ReadWords(reader, node, key, path);
    if (!words.ok()) return words.status();
    *out = std::move(words).value();
  }
  return util::Status::Ok();
}

util::Result<Capabilities> ReadCapabilities(const Reader& reader, const ConfigNode& node, const std::string& path) {
  if (!node.is_map()) return reader.Error(path, "expected a map");
  PV_RETURN_IF_ERROR(reader.OnlyKeys(node, {"requires", "provides", "rules"}, path));
  Capabilities out;
  out.declared = true;
  PV_RETURN_IF_ERROR(ReadProvidesRequires(reader, node, path, out.provides, out.requires_));
  const ConfigNode* rules = node.Find("rules");
  if (rules == nullptr || rules->is_null()) return out;
  const std::string rules_path = config::ChildPath(path, "rules");
  if (!rules->is_sequence()) return reader.Error(rules_path, "expected a list of rules");
  for (std::size_t i = 0; i < rules->items().size(); ++i) {
    const ConfigNode& r = rules->items()[i];
    const std::string where = rules_path + "[" + std::to_string(i) + "]";
    if (!r.is_map()) return reader.Error(where, "expected a map {param, is or is_not, provides, requires}");
    PV_RETURN_IF_ERROR(reader.OnlyKeys(r, {"param", "is", "is_not", "provides", "requires"}, where));
    CapabilityRule rule;
    auto param = reader.String(r, "param", where);
    if (!param.ok()) return param.status();
    rule.param = *param;
    if (rule.param.empty()) return reader.Error(config::ChildPath(where, "param"), "expected a dotted param path");
    const bool has_is = r.Find("is") != nullptr;
    if (has_is == (r.Find("is_not") != nullptr)) return reader.Error(where, "expected exactly one of 'is' and 'is_not'");
    rule.negate = !has_is;
    auto value = reader.String(r, has_is ? "is" : "is_not", where);
    if (!value.ok()) return value.status();
    rule.value = *value;
    PV_RETURN_IF_ERROR(ReadProvidesRequires(reader, r, where, rule.provides, rule.requires_));
    out.rules.push_back(std::move(rule));
  }
  return out;
}

}  // namespace

ConfigNode CapabilitiesToNode(const Capabilities& capabilities) {
  ConfigNode out = ConfigNode::Map();
  out.Set("requires", WordsNode(capabilities.requires_));
  out.Set("provides", WordsNode(capabilities.provides));
  if (!capabilities.rules.empty()) {
    ConfigNode rules = ConfigNode::Sequence();
    for (const CapabilityRule& rule : capabilities.rules) {
      ConfigNode r = ConfigNode::Map();
      r.Set("param", Text(rule.param));
      r.Set(rule.negate ? "is_not" : "is", Text(rule.value));
      if (!rule.provides.empty()) r.Set("provides", WordsNode(rule.provides));
      if (!rule.requires_.empty()) r.Set("requires", WordsNode(rule.requires_));
      rules.Append(std::move(r));
    }
    out.Set("rules", std::move(rules));
  }
  return out;
}

util::Result<std::shared_ptr<const ParamSchema>> SchemaFromNode(const ConfigNode& node, const std::string& path) {
  return ReadSchema(Reader("<schema>"), node, path);
}

std::string EmitManifest(const Manifest& manifest) {
  ConfigNode root = ConfigNode::Map();
  root.Set("posevote_plugin_manifest", ConfigNode::Scalar(std::to_string(kManifestFormat)));
  root.Set("library", Text(manifest.library));
  root.Set("sha256", Text(manifest.sha256));
  ConfigNode abi = ConfigNode::Map();
  abi.Set("abi_version", Unsigned(manifest.abi.abi_version));
  abi.Set("cxx11_abi", Unsigned(manifest.abi.cxx11_abi));
  abi.Set("sizeof_string", Unsigned(manifest.abi.sizeof_string));
  abi.Set("sizeof_registry", Unsigned(manifest.abi.sizeof_registry));
  abi.Set("sizeof_plugin_info", Unsigned(manifest.abi.sizeof_plugin_info));
  abi.Set("sizeof_config_node", Unsigned(manifest.abi.sizeof_config_node));
  abi.Set("compiler", Text(manifest.abi.compiler));
  abi.Set("family", Text(manifest.abi.family));
  root.Set("abi", std::move(abi));
  ConfigNode plugins = ConfigNode::Map();
  for (const ManifestPlugin& plugin : manifest.plugins) {
    ConfigNode entry = ConfigNode::Map();
    entry.Set("description", Text(plugin.description));
    entry.Set("schema", SchemaToNode(*plugin.schema));
    if (plugin.capabilities.declared) entry.Set("capabilities", CapabilitiesToNode(plugin.capabilities));
    plugins.Set(plugin.key, std::move(entry));
  }
  root.Set("plugins", std::move(plugins));
  return "# Written by posevote_plugin_manifest from the library's registration; do not edit.\n" +
         config::EmitYaml(root);
}

util::Result<Manifest> ParseManifest(std::string_view text, const std::string& source) {
  const Reader reader(source);
  util::Diagnostics diagnostics;
  std::optional<ConfigNode> root = config::ParseYamlString(text, source, diagnostics);
  if (!root) {
    std::ostringstream printed;
    diagnostics.Print(printed);
    std::string message = printed.str();
    while (!message.empty() && message.back() == '\n') message.pop_back();
    return reader.Error("", "not valid YAML: " + message);
  }
  if (!root->is_map()) return reader.Error("", "expected a map at the top level");
  PV_RETURN_IF_ERROR(reader.OnlyKeys(*root, {"posevote_plugin_manifest", "library", "sha256", "abi", "plugins"}, ""));
  const ConfigNode* format = root->Find("posevote_plugin_manifest");
  if (format == nullptr || !format->is_scalar() || format->AsInt() != kManifestFormat) {
    return reader.Error("posevote_plugin_manifest", "expected format " + std::to_string(kManifestFormat) +
                                                        " (not a posevote plugin manifest, or one of another version)");
  }
  Manifest manifest;
  auto library = reader.String(*root, "library", "");
  if (!library.ok()) return library.status();
  manifest.library = *library;
  auto sha256 = reader.String(*root, "sha256", "");
  if (!sha256.ok()) return sha256.status();
  manifest.sha256 = *sha256;
  if (manifest.sha256.size() != 64 ||
      manifest.sha256.find_first_not_of("0123456789abcdef") != std::string::npos) {
    return reader.Error("sha256", "expected 64 lowercase hex digits");
  }
  auto abi = reader.Map(*root, "abi", "");
  if (!abi.ok()) return abi.status();
  const ConfigNode& a = **abi;
  PV_RETURN_IF_ERROR(reader.OnlyKeys(a,
                                     {"abi_version", "cxx11_abi", "sizeof_string", "sizeof_registry",
                                      "sizeof_plugin_info", "sizeof_config_node", "compiler", "family"},
                                     "abi"));
  for (auto [key, member] : {std::pair{"abi_version", &ManifestAbi::abi_version},
                             std::pair{"cxx11_abi", &ManifestAbi::cxx11_abi},
                             std::pair{"sizeof_string", &ManifestAbi::sizeof_string},
                             std::pair{"sizeof_registry", &ManifestAbi::sizeof_registry},
                             std::pair{"sizeof_plugin_info", &ManifestAbi::sizeof_plugin_info},
                             std::pair{"sizeof_config_node", &ManifestAbi::sizeof_config_node}}) {
    auto value = reader.Uint32(a, key, "abi");
    if (!value.ok()) return value.status();
    manifest.abi.*member = *value;
  }
  auto compiler = reader.String(a, "compiler", "abi", /*required=*/false);
  if (!compiler.ok()) return compiler.status();
  manifest.abi.compiler = *compiler;
  auto family = reader.String(a, "family", "abi");
  if (!family.ok()) return family.status();
  manifest.abi.family = *family;
  auto plugins = reader.Map(*root, "plugins", "");
  if (!plugins.ok()) return plugins.status();
  for (const config::ConfigEntry& entry : (*plugins)->entries()) {
    const std::string path = config::ChildPath("plugins", entry.key);
    if (!entry.value.is_map()) return reader.Error(path, "expected a map");
    PV_RETURN_IF_ERROR(reader.OnlyKeys(entry.value, {"description", "schema", "capabilities"}, path));
    ManifestPlugin plugin;
    plugin.key = entry.key;
    auto description = reader.String(entry.value, "description", path, /*required=*/false);
    if (!description.ok()) return description.status();
    plugin.description = *description;
    const ConfigNode* schema = entry.value.Find("schema");
    if (schema == nullptr) return reader.Error(config::ChildPath(path, "schema"), "missing (expected a map)");
    auto read = ReadSchema(reader, *schema, config::ChildPath(path, "schema"));
    if (!read.ok()) return read.status();
    plugin.schema = std::move(read).value();
    if (const ConfigNode* capabilities = entry.value.Find("capabilities")) {
      auto declared = ReadCapabilities(reader, *capabilities, config::ChildPath(path, "capabilities"));
      if (!declared.ok()) return declared.status();
      plugin.capabilities = std::move(declared).value();
    }
    manifest.plugins.push_back(std::move(plugin));
  }
  std::sort(manifest.plugins.begin(), manifest.plugins.end(),
            [](const ManifestPlugin& x, const ManifestPlugin& y) { return x.key < y.key; });
  return manifest;
}

util::Result<Manifest> ReadManifest(const std::string& path) {
  std::error_code error;
  const std::uintmax_t size = fs::file_size(path, error);
  if (error) {
    if (error == std::errc::no_such_file_or_directory) return util::NotFound("manifest '" + path + "': file not found");
    return util::IoError("manifest '" + path + "': " + error.message());
  }
  if (size > kMaxManifestBytes) {
    return util::ResourceExhausted("manifest '" + path + "': " + std::to_string(size) + " bytes, more than the " +
                                   std::to_string(kMaxManifestBytes) + " a manifest may have");
  }
  std::ifstream in(path, std::ios::binary);
  std::string text(static_cast<std::size_t>(size), '\0');
  if (!in.read(text.data(), static_cast<std::streamsize>(text.size()))) {
    return util::IoError("manifest '" + path + "': cannot be read");
  }
  return ParseManifest(text, path);
}

}  // namespace posevote::plugin
