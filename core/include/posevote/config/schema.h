// Parameter schemas: each plugin describes its parameters once, and that one description
// validates YAML, fills defaults, prints `posevote plugins --params`, and drives
// `posevote dump-config`.
//
// A plugin writes
//
//   struct Options {
//     double bandwidth_m = 0.04;   // default lives in the struct
//     int max_iterations = 300;
//     std::string variant = "blurring";
//   };
//   config::OptionsSchema<Options> MakeSchema() {
//     config::OptionsSchema<Options> s;
//     s.Add("bandwidth_m", &Options::bandwidth_m).Unit("m").Min(1e-6).Help("Gaussian kernel bandwidth h");
//     s.Add("max_iterations", &Options::max_iterations).Min(1).Help("iteration cap");
//     s.Add("variant", &Options::variant).Choices({"blurring", "classic"}).Help("...");
//     return s;
//   }
//
// and gets a type-erased ParamSchema (schema()) for validation and docs plus Read() to turn a
// validated node into Options. Defaults are read from a default-constructed Options, so they
// cannot drift from the struct.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/util/check.h"
#include "posevote/util/diagnostics.h"

namespace posevote::config {

enum class ParamType {
  kBool,
  kInt,
  kFloat,
  kString,
  kEnum,        // a string from `choices`
  kIntList,
  kFloatList,
  kStringList,
  kMap,         // a nested schema
  kComponent,   // {type: kind/name, params: {...}} validated by the named plugin's schema
  kComponentList,  // a sequence of components, each may carry extra keys named in `nested`
};
std::string_view ParamTypeName(ParamType type);  // "bool", "int", "float", ...

class ParamSchema;

struct ParamSpec {
  std::string name;
  ParamType type = ParamType::kString;
  ConfigNode default_value;            // scalar/sequence/map as it would be written in YAML; Null = no default
  bool required = false;               // required params have no default
  std::optional<double> min;           // inclusive, for int/float and list elements
  std::optional<double> max;           // inclusive
  std::string unit;                    // "m", "deg", "" ...
  std::string help;                    // one line
  std::vector<std::string> choices;    // for kEnum
  std::string component_kind;          // for kComponent(List): the plugin kind, e.g. "backbone"
  std::shared_ptr<const ParamSchema> nested;  // for kMap; for kComponentList: extra per-item keys
  // Also accept this bare string for a component: `solver: solver/kabsch`.
  // (Components always accept both the map and the bare-string form.)
};

// Looks up the schema of a component plugin; supplied by the plugin layer so that config does
// not depend on it. Returns nullptr and writes a diagnostic (with known keys and a "did you
// mean") when `key` is not a registered plugin of `kind`.
class ComponentResolver {
 public:
  virtual ~ComponentResolver() = default;
  virtual const ParamSchema* FindSchema(const std::string& kind, const std::string& key,
                                        const util::SourceMark& mark, const std::string& path,
                                        util::Diagnostics& diagnostics) const = 0;
};

// An ordered list of parameter specs. Immutable once built.
class ParamSchema {
 public:
  ParamSchema() = default;
  ParamSpec& Add(ParamSpec spec);  // PV_CHECKs against duplicate names
  const std::vector<ParamSpec>& specs() const { return specs_; }
  const ParamSpec* Find(std::string_view name) const;
  std::vector<std::string> Names() const;
  // If true, keys not in the schema are accepted and kept as they are (for free-form maps).
  bool allow_unknown_keys = false;

  // Validates `node` (a map, or Null meaning "all defaults") against this schema and returns
  // the resolved map: every param present, defaults filled, ints written where floats are
  // expected kept as written. All problems are appended to diagnostics, each naming
  // `path_prefix + "." + name`; unknown keys get a "did you mean". `resolver` may be null
  // when the schema has no component params.
  ConfigNode Resolve(const ConfigNode& node, const std::string& path_prefix,
                     const ComponentResolver* resolver, util::Diagnostics& diagnostics) const;

  // Human-readable table: name, type, default, range, unit, help (one line each), indented
  // by `indent` spaces; nested maps are listed under their parent.
  std::string Describe(int indent = 0) const;

 private:
  std::vector<ParamSpec> specs_;
};

// A validated component reference: {type: kind/name, params: resolved map}.
struct ComponentConfig {
  std::string type;    // "voter/wvwv"
  ConfigNode params;   // resolved by that plugin's schema (defaults filled)
  ConfigNode extra;    // for component lists: the item's extra keys (e.g. `at: ds3`), resolved
  util::SourceMark mark;
};

namespace detail {
template <typename T>
struct ParamTypeOf;
template <> struct ParamTypeOf<bool> { static constexpr ParamType value = ParamType::kBool; };
template <> struct ParamTypeOf<int> { static constexpr ParamType value = ParamType::kInt; };
template <> struct ParamTypeOf<std::int64_t> { static constexpr ParamType value = ParamType::kInt; };
template <> struct ParamTypeOf<double> { static constexpr ParamType value = ParamType::kFloat; };
template <> struct ParamTypeOf<float> { static constexpr ParamType value = ParamType::kFloat; };
template <> struct ParamTypeOf<std::string> { static constexpr ParamType value = ParamType::kString; };
template <> struct ParamTypeOf<std::vector<int>> { static constexpr ParamType value = ParamType::kIntList; };
template <> struct ParamTypeOf<std::vector<double>> { static constexpr ParamType value = ParamType::kFloatList; };
template <> struct ParamTypeOf<std::vector<std::string>> { static constexpr ParamType value = ParamType::kStringList; };
template <> struct ParamTypeOf<ComponentConfig> { static constexpr ParamType value = ParamType::kComponent; };
template <> struct ParamTypeOf<std::vector<ComponentConfig>> { static constexpr ParamType value = ParamType::kComponentList; };

// Conversions between C++ values and ConfigNodes, used for defaults and for Read().
ConfigNode ToNode(bool v);
ConfigNode ToNode(std::int64_t v);
ConfigNode ToNode(int v);
ConfigNode ToNode(double v);
ConfigNode ToNode(float v);
ConfigNode ToNode(const std::string& v);
ConfigNode ToNode(const std::vector<int>& v);
ConfigNode ToNode(const std::vector<double>& v);
ConfigNode ToNode(const std::vector<std::string>& v);
ConfigNode ToNode(const ComponentConfig& v);
ConfigNode ToNode(const std::vector<ComponentConfig>& v);
// FromNode expects a node that Resolve() accepted for that type (PV_CHECK otherwise).
void FromNode(const ConfigNode& n, bool& v);
void FromNode(const ConfigNode& n, std::int64_t& v);
void FromNode(const ConfigNode& n, int& v);
void FromNode(const ConfigNode& n, double& v);
void FromNode(const ConfigNode& n, float& v);
void FromNode(const ConfigNode& n, std::string& v);
void FromNode(const ConfigNode& n, std::vector<int>& v);
void FromNode(const ConfigNode& n, std::vector<double>& v);
void FromNode(const ConfigNode& n, std::vector<std::string>& v);
void FromNode(const ConfigNode& n, ComponentConfig& v);
void FromNode(const ConfigNode& n, std::vector<ComponentConfig>& v);
}  // namespace detail

// Typed builder over an Options struct; see the file comment.
template <typename Options>
class OptionsSchema {
 public:
  class SpecBuilder {
   public:
    SpecBuilder(ParamSpec* spec) : spec_(spec) {}  // NOLINT
    SpecBuilder& Help(std::string text) { spec_->help = std::move(text); return *this; }
    SpecBuilder& Unit(std::string unit) { spec_->unit = std::move(unit); return *this; }
    SpecBuilder& Min(double v) { spec_->min = v; return *this; }
    SpecBuilder& Max(double v) { spec_->max = v; return *this; }
    SpecBuilder& Range(double lo, double hi) { spec_->min = lo; spec_->max = hi; return *this; }
    SpecBuilder& Choices(std::vector<std::string> c) {
      PV_CHECK(spec_->type == ParamType::kString);
      spec_->type = ParamType::kEnum;
      spec_->choices = std::move(c);
      return *this;
    }
    SpecBuilder& Required() { spec_->required = true; spec_->default_value = ConfigNode::Null(); return *this; }
    SpecBuilder& Kind(std::string kind) { spec_->component_kind = std::move(kind); return *this; }
    // For component lists: the extra keys each item may carry, e.g. `at`.
    SpecBuilder& ItemKeys(std::shared_ptr<const ParamSchema> keys) { spec_->nested = std::move(keys); return *this; }

   private:
    ParamSpec* spec_;
  };

  OptionsSchema() : schema_(std::make_shared<ParamSchema>()) {}

  template <typename T>
  SpecBuilder Add(std::string name, T Options::*member) {
    ParamSpec spec;
    spec.name = name;
    spec.type = detail::ParamTypeOf<T>::value;
    const Options defaults{};
    spec.default_value = detail::ToNode(defaults.*member);
    if constexpr (std::is_same_v<T, ComponentConfig>) {
      if ((defaults.*member).type.empty()) spec.default_value = ConfigNode::Null();
    }
    ParamSpec& added = schema_->Add(std::move(spec));
    readers_.push_back([name, member](const ConfigNode& resolved, Options& out) {
      const ConfigNode* n = resolved.Find(name);
      if (n != nullptr && !n->is_null()) detail::FromNode(*n, out.*member);
    });
    return SpecBuilder(&added);
  }

  // A nested map of options, described by its own schema.
  template <typename Sub>
  SpecBuilder AddNested(std::string name, Sub Options::*member, const OptionsSchema<Sub>& sub) {
    ParamSpec spec;
    spec.name = name;
    spec.type = ParamType::kMap;
    spec.nested = sub.shared_schema();
    spec.default_value = sub.DefaultsNode();
    ParamSpec& added = schema_->Add(std::move(spec));
    readers_.push_back([name, member, sub](const ConfigNode& resolved, Options& out) {
      const ConfigNode* n = resolved.Find(name);
      if (n != nullptr && n->is_map()) out.*member = sub.Read(*n);
    });
    return SpecBuilder(&added);
  }

  const ParamSchema& schema() const { return *schema_; }
  std::shared_ptr<const ParamSchema> shared_schema() const { return schema_; }

  // Options from a node that schema().Resolve() produced without errors.
  Options Read(const ConfigNode& resolved) const {
    Options out{};
    for (const auto& reader : readers_) reader(resolved, out);
    return out;
  }

  // The defaults as a resolved map.
  ConfigNode DefaultsNode() const {
    ConfigNode map = ConfigNode::Map();
    for (const ParamSpec& spec : schema_->specs()) map.Set(spec.name, spec.default_value);
    return map;
  }

 private:
  std::shared_ptr<ParamSchema> schema_;
  std::vector<std::function<void(const ConfigNode&, Options&)>> readers_;
};

}  // namespace posevote::config
