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
//     s.Add("variant", &Options::variant)   // an enum class Variant member
//         .Choices({{"blurring", Variant::kBlurring}, {"classic", Variant::kClassic}})
//         .Help("...");
//     s.Rule("max_iterations >= min_iterations", {"max_iterations", "min_iterations"},
//            [](const Options& o) { return o.max_iterations >= o.min_iterations ? "" : "..."; });
//     return s;
//   }
//
// and gets a type-erased ParamSchema (schema()) for validation and docs plus Read() to turn a
// validated node into Options. Defaults are read from a default-constructed Options, so they
// cannot drift from the struct. Every rule an option obeys is written here once: per-param
// ranges and choices, and cross-field rules (Rule) checked on the filled struct. Resolve applies
// them to YAML, `--set` and dump-config; Validate(options) applies the same checks to a struct
// built in code (a plugin's static Create); the registry applies them when it creates a plugin.
// Enum options are typed in C++ and written, listed and dumped as their strings.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/util/check.h"
#include "posevote/util/diagnostics.h"
#include "posevote/util/status.h"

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
  // Components always accept both the map and the bare-string form (`solver: solver/kabsch`).
  bool is_int32 = false;               // kInt/kIntList read into `int`: values must fit in 32 bits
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

// A rule over several params of one map (cross-field), checked by Resolve once every param of
// the map passed its own checks.
struct ParamRule {
  std::string description;          // "heads divides dim": listed by Describe
  std::vector<std::string> params;  // the params it reads (at least one); reported at the first
  // "" when `resolved` (the map's resolved params) satisfies the rule, else what is wrong. Empty
  // for a rule read from a manifest (plugin/manifest.h): listed, and checked by the library
  // when it makes the plugin.
  std::function<std::string(const ConfigNode& resolved)> check;
};

// An ordered list of parameter specs. Immutable once built.
class ParamSchema {
 public:
  ParamSchema() = default;
  ParamSpec& Add(ParamSpec spec);  // PV_CHECKs against duplicate names
  void AddRule(ParamRule rule);    // PV_CHECKs that it names params of this schema
  const std::vector<ParamSpec>& specs() const { return specs_; }
  const std::vector<ParamRule>& rules() const { return rules_; }
  const ParamSpec* Find(std::string_view name) const;
  std::vector<std::string> Names() const;
  // If true, keys not in the schema are accepted and kept as they are (for free-form maps).
  bool allow_unknown_keys = false;

  // Validates `node` (a map, or Null meaning "all defaults") against this schema and returns
  // the resolved map: every param present in schema order, defaults filled (Null for optional
  // params without one), ints written where floats are expected kept as written, unknown keys
  // kept after the params when allow_unknown_keys. A param written as null takes its default.
  // Components resolve to {type: kind/name, params: {resolved}} (list items add their item
  // keys). Written nodes keep their marks; filled defaults take the mark of the enclosing map.
  // All problems are appended to diagnostics, each naming `path_prefix + "." + name` (list
  // items as `name[3]`); unknown keys and enum choices get a "did you mean". The rules of a map
  // whose params are all valid are checked last, each reported at the mark and path of the first
  // param it names. An invalid value
  // is replaced by Null, so Read() on the result never aborts. `resolver` may be null when the
  // schema has no component params (a component then is an error, not a crash).
  ConfigNode Resolve(const ConfigNode& node, const std::string& path_prefix,
                     const ComponentResolver* resolver, util::Diagnostics& diagnostics) const;

  // Human-readable table: name, type, default, range and unit, help (one aligned line each),
  // indented by `indent` spaces; nested maps (and component list item keys) are listed under
  // their parent, two spaces further in. Enums show their choices in the type column.
  std::string Describe(int indent = 0) const;

  // `params` (a map, or Null) with every top-level param it lacks set to its default (Null for
  // a param without one); Defaults() is WithDefaults of an empty map.
  ConfigNode WithDefaults(const ConfigNode& params) const;
  ConfigNode Defaults() const { return WithDefaults(ConfigNode::Map()); }

 private:
  std::vector<ParamSpec> specs_;
  std::vector<ParamRule> rules_;
};

// OK, or kInvalidArgument whose message lists the errors of `diagnostics`, one per line
// ("FILE:LINE:COL: error: path: message"; "path: message" where the mark has no file).
util::Status ErrorsToStatus(const util::Diagnostics& diagnostics);

// A resolver that takes any component's params as they are (OptionsSchema::Validate).
const ComponentResolver& UncheckedComponents();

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
  using Reader = std::function<void(const ConfigNode&, Options&)>;
  using Writer = std::function<void(const Options&, ConfigNode&)>;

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

   protected:
    ParamSpec* spec_;
  };

  // For an enum member: Choices names each value's string, in the order listed.
  template <typename E>
  class EnumSpecBuilder : public SpecBuilder {
   public:
    using Table = std::vector<std::pair<std::string, E>>;
    EnumSpecBuilder(ParamSpec* spec, std::shared_ptr<Table> table, E default_value)
        : SpecBuilder(spec), table_(std::move(table)), default_value_(default_value) {}
    // PV_CHECKs that the struct's default is one of them.
    SpecBuilder& Choices(Table choices) {
      PV_CHECK(table_->empty() && !choices.empty());
      *table_ = std::move(choices);
      for (const auto& [word, value] : *table_) {
        this->spec_->choices.push_back(word);
        if (value == default_value_) this->spec_->default_value = detail::ToNode(word);
      }
      PV_CHECK_MSG(!this->spec_->default_value.is_null(),
                   "the default of enum parameter '" << this->spec_->name << "' is not one of its choices");
      return *this;
    }

   private:
    std::shared_ptr<Table> table_;
    E default_value_;
  };

  OptionsSchema()
      : schema_(std::make_shared<ParamSchema>()),
        readers_(std::make_shared<std::vector<Reader>>()),
        writers_(std::make_shared<std::vector<Writer>>()) {}

  template <typename T>
    requires(!std::is_enum_v<T>)
  SpecBuilder Add(std::string name, T Options::*member) {
    ParamSpec spec;
    spec.name = name;
    spec.type = detail::ParamTypeOf<T>::value;
    const Options defaults{};
    spec.default_value = detail::ToNode(defaults.*member);
    spec.is_int32 = std::is_same_v<T, int> || std::is_same_v<T, std::vector<int>>;
    if constexpr (std::is_same_v<T, ComponentConfig>) {
      if ((defaults.*member).type.empty()) spec.default_value = ConfigNode::Null();
    }
    ParamSpec& added = schema_->Add(std::move(spec));
    readers_->push_back([name, member](const ConfigNode& resolved, Options& out) {
      const ConfigNode* n = resolved.Find(name);
      if (n != nullptr && !n->is_null()) detail::FromNode(*n, out.*member);
    });
    writers_->push_back([name, member](const Options& in, ConfigNode& map) { map.Set(name, detail::ToNode(in.*member)); });
    return SpecBuilder(&added);
  }

  // An enum member, written as one of the strings that Choices gives (PV_CHECK on use without).
  template <typename E>
    requires std::is_enum_v<E>
  EnumSpecBuilder<E> Add(std::string name, E Options::*member) {
    using Table = typename EnumSpecBuilder<E>::Table;
    ParamSpec spec;
    spec.name = name;
    spec.type = ParamType::kEnum;
    spec.default_value = ConfigNode::Null();
    ParamSpec& added = schema_->Add(std::move(spec));
    auto table = std::make_shared<Table>();
    readers_->push_back([name, member, table](const ConfigNode& resolved, Options& out) {
      const ConfigNode* n = resolved.Find(name);
      if (n == nullptr || n->is_null()) return;
      PV_CHECK_MSG(!table->empty(), "enum parameter '" << name << "' has no Choices");
      for (const auto& [word, value] : *table) {
        if (n->is_scalar() && n->scalar() == word) {
          out.*member = value;
          return;
        }
      }
      PV_CHECK_MSG(false, "enum parameter '" << name << "': '" << n->scalar() << "' is not a choice");
    });
    writers_->push_back([name, member, table](const Options& in, ConfigNode& map) {
      for (const auto& [word, value] : *table) {
        if (value == in.*member) {
          map.Set(name, detail::ToNode(word));
          return;
        }
      }
      // Not a listed value: written as its number, which Resolve refuses as an unknown choice.
      map.Set(name, detail::ToNode(std::to_string(static_cast<long long>(in.*member))));
    });
    return EnumSpecBuilder<E>(&added, table, Options{}.*member);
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
    readers_->push_back([name, member, sub](const ConfigNode& resolved, Options& out) {
      const ConfigNode* n = resolved.Find(name);
      if (n != nullptr && n->is_map()) out.*member = sub.Read(*n);
    });
    writers_->push_back([name, member, sub](const Options& in, ConfigNode& map) { map.Set(name, sub.Write(in.*member)); });
    return SpecBuilder(&added);
  }

  // A cross-field rule over `params` (names added before or after), checked on the filled
  // struct: `check` returns "" when the options satisfy it, else what is wrong, with the values
  // ("heads (3) must divide dim (512)"). See ParamRule.
  void Rule(std::string description, std::vector<std::string> params, std::function<std::string(const Options&)> check) {
    schema_->AddRule({std::move(description), std::move(params),
                      [readers = readers_, check = std::move(check)](const ConfigNode& resolved) {
                        Options options{};
                        for (const Reader& reader : *readers) reader(resolved, options);
                        return check(options);
                      }});
  }

  const ParamSchema& schema() const { return *schema_; }
  std::shared_ptr<const ParamSchema> shared_schema() const { return schema_; }

  // Options from a node that schema().Resolve() produced without errors.
  Options Read(const ConfigNode& resolved) const {
    Options out{};
    for (const Reader& reader : *readers_) reader(resolved, out);
    return out;
  }

  // `options` as a params map (enums as their strings): what Read() would turn back into them.
  ConfigNode Write(const Options& options) const {
    ConfigNode map = ConfigNode::Map();
    for (const Writer& writer : *writers_) writer(options, map);
    return map;
  }

  // The schema's checks (ranges, choices, rules) on options built in code: OK, or
  // kInvalidArgument listing every error as "path.param: message", the same message Resolve
  // gives for the same value in a file. Component params are not resolved here (their own
  // plugin checks them when it is created).
  util::Status Validate(const Options& options, const std::string& path) const {
    util::Diagnostics diagnostics;
    schema_->Resolve(Write(options), path, &UncheckedComponents(), diagnostics);
    return ErrorsToStatus(diagnostics);
  }

  // The defaults as a resolved map.
  ConfigNode DefaultsNode() const { return schema_->Defaults(); }

 private:
  std::shared_ptr<ParamSchema> schema_;
  std::shared_ptr<std::vector<Reader>> readers_;
  std::shared_ptr<std::vector<Writer>> writers_;
};

}  // namespace posevote::config
