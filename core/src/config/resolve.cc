// ParamSchema::Resolve (validation of a config tree against a schema, defaults filled, component
// params resolved through the plugin registry) and ParamSchema::Describe (the parameter table of
// `posevote plugins --params`).
#include <algorithm>
#include <charconv>
#include <limits>
#include <optional>

#include "posevote/config/node.h"
#include "posevote/config/schema.h"
#include "posevote/util/strings.h"

namespace posevote::config {

namespace {

// Shortest text that reads back as `v` ("1", "0.04", "1e-06"), for ranges.
std::string FormatNumber(double v) {
  char buffer[64];
  auto [end, ec] = std::to_chars(buffer, buffer + sizeof(buffer), v);
  PV_CHECK(ec == std::errc());
  return std::string(buffer, end);
}

std::string WithArticle(std::string_view noun) {
  const bool vowel = !noun.empty() && std::string_view("aeiou").find(noun.front()) != std::string_view::npos;
  return (vowel ? "an " : "a ") + std::string(noun);
}

// How a written value reads in a message: "the float 0.5", "the string \"3\"", "'maybe'", "a map".
std::string DescribeValue(const ConfigNode& node) {
  switch (node.type()) {
    case ConfigNode::Type::kNull:
      return "null";
    case ConfigNode::Type::kSequence:
      return "a sequence";
    case ConfigNode::Type::kMap:
      return "a map";
    case ConfigNode::Type::kScalar:
      break;
  }
  const std::string& text = node.scalar();
  if (node.quoted()) return "the string \"" + text + "\"";
  if (node.AsInt()) return "the int " + text;
  if (node.AsFloat()) return "the float " + text;
  if (node.AsBool()) return "the bool " + text;
  return "'" + text + "'";
}

// True for decimal integer text, whether or not it fits in 64 bits.
bool IsIntegerText(const ConfigNode& node) {
  if (!node.is_scalar() || node.quoted()) return false;
  std::string_view text = node.scalar();
  if (!text.empty() && (text.front() == '-' || text.front() == '+')) text.remove_prefix(1);
  return !text.empty() && std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// "[0.001, 1] m", ">= 1", "<= 10 deg", "m" (a unit, no bounds), or "".
std::string RangeText(const ParamSpec& spec) {
  std::string range;
  if (spec.min && spec.max) {
    range = "[" + FormatNumber(*spec.min) + ", " + FormatNumber(*spec.max) + "]";
  } else if (spec.min) {
    range = ">= " + FormatNumber(*spec.min);
  } else if (spec.max) {
    range = "<= " + FormatNumber(*spec.max);
  }
  if (!spec.unit.empty()) range += (range.empty() ? "" : " ") + spec.unit;
  return range;
}

std::string UnknownKeyMessage(const std::string& key, const std::vector<std::string>& known) {
  std::string message = "unknown key '" + key + "'";
  const std::string hint = util::DidYouMean(key, known);
  if (!hint.empty()) return message + hint;
  if (known.empty()) return message + " (this takes no parameters)";
  return message + "; known keys: " + util::Join(known, ", ");
}

// Gives every node of a filled-in default the mark of the map it was filled into.
void Remark(ConfigNode& node, const util::SourceMark& mark) {
  node.set_mark(mark);
  if (node.is_sequence()) {
    for (ConfigNode& item : node.mutable_items()) Remark(item, mark);
  } else if (node.is_map()) {
    for (ConfigEntry& entry : node.mutable_entries()) {
      entry.key_mark = mark;
      Remark(entry.value, mark);
    }
  }
}

// One Resolve() call: the resolver and the diagnostics shared by the recursion.
class Validator {
 public:
  Validator(const ComponentResolver* resolver, util::Diagnostics& diagnostics)
      : resolver_(resolver), diagnostics_(diagnostics) {}

  ConfigNode Map(const ParamSchema& schema, const ConfigNode& node, const std::string& path) {
    const std::size_t errors_before = diagnostics_.num_errors();
    const bool is_map = node.is_map();
    if (!is_map && !node.is_null()) {
      diagnostics_.Error(node.mark(), path, "expected a map, got " + DescribeValue(node));
    }
    const std::vector<ParamSpec>& specs = schema.specs();
    // Written values are checked in file order, so that diagnostics come in file order too.
    std::vector<const ConfigEntry*> written(specs.size(), nullptr);
    std::vector<ConfigNode> values(specs.size());
    std::vector<ConfigEntry> kept_unknown;
    if (is_map) {
      for (const ConfigEntry& entry : node.entries()) {
        const ParamSpec* spec = schema.Find(entry.key);
        if (spec == nullptr) {
          if (schema.allow_unknown_keys) {
            kept_unknown.push_back(entry);
          } else {
            diagnostics_.Error(entry.key_mark, ChildPath(path, entry.key),
                               UnknownKeyMessage(entry.key, schema.Names()));
          }
          continue;
        }
        const auto i = static_cast<std::size_t>(spec - specs.data());
        written[i] = &entry;
        if (entry.value.is_null()) continue;
        std::optional<ConfigNode> value = Value(*spec, entry.value, ChildPath(path, spec->name));
        values[i] = value ? std::move(*value) : ConfigNode::Null(entry.value.mark());
      }
    }
    ConfigNode out = ConfigNode::Map(node.mark());
    for (std::size_t i = 0; i < specs.size(); ++i) {
      const ParamSpec& spec = specs[i];
      const ConfigEntry* entry = written[i];
      if (entry != nullptr && !entry->value.is_null()) {
        out.mutable_entries().push_back({spec.name, entry->key_mark, std::move(values[i])});
        continue;
      }
      // Absent, or written as null: the default, marked where it was filled in.
      const std::string child = ChildPath(path, spec.name);
      const util::SourceMark& mark = entry != nullptr ? entry->value.mark() : node.mark();
      if (spec.required && (is_map || node.is_null())) {
        diagnostics_.Error(mark, child,
                           entry != nullptr ? "required key '" + spec.name + "' has no value"
                                            : "missing required key '" + spec.name + "'");
      }
      out.mutable_entries().push_back(
          {spec.name, entry != nullptr ? entry->key_mark : mark, Default(spec, mark, child)});
    }
    for (ConfigEntry& entry : kept_unknown) out.mutable_entries().push_back(std::move(entry));
    if (diagnostics_.num_errors() == errors_before) Rules(schema, out, path);
    return out;
  }

 private:
  // The cross-field rules of a map whose params are all valid, each reported at its first param.
  void Rules(const ParamSchema& schema, const ConfigNode& resolved, const std::string& path) {
    for (const ParamRule& rule : schema.rules()) {
      if (!rule.check) continue;  // read from a manifest: the library checks it when it makes the plugin
      const std::string message = rule.check(resolved);
      if (message.empty()) continue;
      const ConfigNode* first = resolved.Find(rule.params.front());
      diagnostics_.Error(first != nullptr ? first->mark() : resolved.mark(), ChildPath(path, rule.params.front()),
                         message);
    }
  }

  ConfigNode Default(const ParamSpec& spec, const util::SourceMark& mark, const std::string& path) {
    if (spec.required || spec.default_value.is_null()) return ConfigNode::Null(mark);
    ConfigNode value = spec.default_value;
    Remark(value, mark);
    std::optional<ConfigNode> resolved = Value(spec, value, path);
    return resolved ? std::move(*resolved) : ConfigNode::Null(mark);
  }

  // The resolved form of a written value, or nullopt after reporting why it is not valid.
  std::optional<ConfigNode> Value(const ParamSpec& spec, const ConfigNode& value, const std::string& path) {
    switch (spec.type) {
      case ParamType::kBool:
      case ParamType::kInt:
      case ParamType::kFloat:
      case ParamType::kString:
      case ParamType::kEnum:
        return Scalar(spec, spec.type, value, path);
      case ParamType::kIntList:
        return List(spec, ParamType::kInt, value, path);
      case ParamType::kFloatList:
        return List(spec, ParamType::kFloat, value, path);
      case ParamType::kStringList:
        return List(spec, ParamType::kString, value, path);
      case ParamType::kMap:
        if (spec.nested != nullptr) return Map(*spec.nested, value, path);
        if (value.is_map()) return value;
        diagnostics_.Error(value.mark(), path, "expected a map, got " + DescribeValue(value));
        return std::nullopt;
      case ParamType::kComponent:
        return Component(spec, value, path, nullptr);
      case ParamType::kComponentList:
        return ComponentList(spec, value, path);
    }
    return std::nullopt;
  }

  std::optional<ConfigNode> Scalar(const ParamSpec& spec, ParamType type, const ConfigNode& value,
                                   const std::string& path) {
    const auto fail = [&](const std::string& message) {
      diagnostics_.Error(value.mark(), path, message);
      return std::nullopt;
    };
    if (!value.is_scalar()) {
      if (type == ParamType::kEnum) {
        return fail("expected one of " + util::Join(spec.choices, ", ") + ", got " + DescribeValue(value));
      }
      return fail("expected " + WithArticle(ParamTypeName(type)) + ", got " + DescribeValue(value));
    }
    switch (type) {
      case ParamType::kBool:
        if (!value.AsBool()) return fail("expected a bool (true or false), got " + DescribeValue(value));
        break;
      case ParamType::kInt: {
        const std::optional<std::int64_t> v = value.AsInt();
        if (!v && IsIntegerText(value)) return fail("the int " + value.scalar() + " does not fit in 64 bits");
        if (!v) return fail("expected an int, got " + DescribeValue(value));
        if (spec.is_int32 && (*v < std::numeric_limits<int>::min() || *v > std::numeric_limits<int>::max())) {
          return fail("the int " + value.scalar() + " does not fit in 32 bits");
        }
        if (!InRange(spec, static_cast<double>(*v), value, path)) return std::nullopt;
        break;
      }
      case ParamType::kFloat: {
        const std::optional<double> v = value.AsFloat();
        if (!v) return fail("expected a float, got " + DescribeValue(value));
        if (!InRange(spec, *v, value, path)) return std::nullopt;
        break;
      }
      case ParamType::kEnum:
        if (std::find(spec.choices.begin(), spec.choices.end(), value.scalar()) == spec.choices.end()) {
          return fail("unknown choice '" + value.scalar() + "'" + util::DidYouMean(value.scalar(), spec.choices) +
                      "; expected one of " + util::Join(spec.choices, ", "));
        }
        break;
      default:
        break;
    }
    return value;
  }

  bool InRange(const ParamSpec& spec, double v, const ConfigNode& value, const std::string& path) {
    if ((!spec.min || v >= *spec.min) && (!spec.max || v <= *spec.max)) return true;
    const std::string range = RangeText(spec);
    const bool bounded = spec.min && spec.max;
    diagnostics_.Error(value.mark(), path,
                       value.scalar() + (spec.unit.empty() ? "" : " " + spec.unit) +
                           " is out of range: expected a value " + (bounded ? "in " : "") + range);
    return false;
  }

  // A sequence whose items `resolve_item(item, item_path)` all accept, or nullopt after the errors.
  template <typename ResolveItem>
  std::optional<ConfigNode> Sequence(const ConfigNode& value, const std::string& path, const std::string& expected,
                                     ResolveItem resolve_item) {
    if (!value.is_sequence()) {
      diagnostics_.Error(value.mark(), path, "expected " + expected + ", got " + DescribeValue(value));
      return std::nullopt;
    }
    ConfigNode out = ConfigNode::Sequence(value.mark());
    bool ok = true;
    for (std::size_t i = 0; i < value.items().size(); ++i) {
      std::optional<ConfigNode> item = resolve_item(value.items()[i], ItemPath(path, i));
      if (item) {
        out.Append(std::move(*item));
      } else {
        ok = false;
      }
    }
    if (!ok) return std::nullopt;
    return out;
  }

  std::optional<ConfigNode> List(const ParamSpec& spec, ParamType element, const ConfigNode& value,
                                 const std::string& path) {
    return Sequence(
        value, path, WithArticle(ParamTypeName(spec.type)),
        [&](const ConfigNode& item, const std::string& item_path) { return Scalar(spec, element, item, item_path); });
  }

  // `kind/name` or {type: kind/name, params: {...}} (plus `item_keys` for component list items),
  // resolved to {type: kind/name, params: {resolved}, item keys...}.
  std::optional<ConfigNode> Component(const ParamSpec& spec, const ConfigNode& value, const std::string& path,
                                      const ParamSchema* item_keys) {
    const std::string& kind = spec.component_kind;
    const ConfigEntry* type_entry = nullptr;
    const ConfigEntry* params_entry = nullptr;
    ConfigNode extra = ConfigNode::Map(value.mark());
    if (value.is_map()) {
      std::vector<std::string> known = {"type", "params"};
      if (item_keys != nullptr) {
        for (const std::string& name : item_keys->Names()) known.push_back(name);
      }
      for (const ConfigEntry& entry : value.entries()) {
        if (entry.key == "type") {
          type_entry = &entry;
        } else if (entry.key == "params") {
          params_entry = &entry;
        } else if (item_keys != nullptr && (item_keys->allow_unknown_keys || item_keys->Find(entry.key) != nullptr)) {
          extra.mutable_entries().push_back(entry);
        } else {
          diagnostics_.Error(entry.key_mark, ChildPath(path, entry.key),
                             "unknown key '" + entry.key + "'" + util::DidYouMean(entry.key, known) +
                                 "; a component takes only " + util::Join(known, ", "));
        }
      }
      if (item_keys != nullptr) extra = Map(*item_keys, extra, path);
    } else if (!value.is_scalar()) {
      diagnostics_.Error(value.mark(), path,
                         "expected " + WithArticle(kind) + " plugin name or a map {type: " + kind +
                             "/..., params: {...}}, got " + DescribeValue(value));
      return std::nullopt;
    } else if (item_keys != nullptr) {
      extra = Map(*item_keys, ConfigNode::Null(value.mark()), path);
    }

    const std::string type_path = ChildPath(path, "type");
    const ConfigNode& type = type_entry != nullptr ? type_entry->value : value;
    if (value.is_map() && (type_entry == nullptr || type.is_null())) {
      diagnostics_.Error(type_entry != nullptr ? type.mark() : value.mark(), type_path,
                         "missing required key 'type' (the plugin name, " + kind + "/...)");
      return std::nullopt;
    }
    if (!type.is_scalar() || type.scalar().empty()) {
      diagnostics_.Error(type.mark(), type_path,
                         "expected a plugin name (" + kind + "/...), got " + DescribeValue(type));
      return std::nullopt;
    }
    if (resolver_ == nullptr) {
      diagnostics_.Error(type.mark(), type_path,
                         "cannot resolve '" + type.scalar() + "': no plugin registry was given");
      return std::nullopt;
    }
    const ParamSchema* schema = resolver_->FindSchema(kind, type.scalar(), type.mark(), type_path, diagnostics_);
    if (schema == nullptr) return std::nullopt;

    ConfigNode out = ConfigNode::Map(value.mark());
    out.Set("type", type, type_entry != nullptr ? type_entry->key_mark : value.mark());
    const ConfigNode params = params_entry != nullptr ? params_entry->value : ConfigNode::Null(value.mark());
    out.Set("params", Map(*schema, params, ChildPath(path, "params")),
            params_entry != nullptr ? params_entry->key_mark : value.mark());
    for (ConfigEntry& entry : extra.mutable_entries()) out.mutable_entries().push_back(std::move(entry));
    return out;
  }

  std::optional<ConfigNode> ComponentList(const ParamSpec& spec, const ConfigNode& value, const std::string& path) {
    return Sequence(value, path, "a list of " + spec.component_kind + " components",
                    [&](const ConfigNode& item, const std::string& item_path) {
                      return Component(spec, item, item_path, spec.nested.get());
                    });
  }

  const ComponentResolver* resolver_;
  util::Diagnostics& diagnostics_;
};

// --- Describe ------------------------------------------------------------------------------

struct DescribeRow {
  std::string name;
  std::string type;
  std::string default_text;
  std::string range;
  std::string help;
};

std::string TypeText(const ParamSpec& spec) {
  switch (spec.type) {
    case ParamType::kEnum:
      return "enum(" + util::Join(spec.choices, "|") + ")";
    case ParamType::kComponent:
      return "component(" + spec.component_kind + ")";
    case ParamType::kComponentList:
      return "list of component(" + spec.component_kind + ")";
    default:
      return std::string(ParamTypeName(spec.type));
  }
}

std::string DefaultText(const ParamSpec& spec) {
  if (spec.required) return "required";
  if (spec.type == ParamType::kMap) return "";
  const ConfigNode& value = spec.default_value;
  if (value.is_null()) return "-";
  // A component without params reads best as its bare name.
  const ConfigNode* params = value.Find("type") != nullptr ? value.Find("params") : nullptr;
  if (spec.type == ParamType::kComponent && params != nullptr && value.entries().size() == 2 &&
      (params->is_null() || (params->is_map() && params->entries().empty()))) {
    return EmitYamlInline(*value.Find("type"));
  }
  return EmitYamlInline(value);
}

void CollectRows(const ParamSchema& schema, int depth, std::vector<DescribeRow>& rows) {
  const std::string margin(static_cast<std::size_t>(2 * depth), ' ');
  for (const ParamSpec& spec : schema.specs()) {
    rows.push_back({margin + spec.name, TypeText(spec), DefaultText(spec), RangeText(spec), spec.help});
    if (spec.nested != nullptr && (spec.type == ParamType::kMap || spec.type == ParamType::kComponentList)) {
      CollectRows(*spec.nested, depth + 1, rows);
    }
  }
  for (const ParamRule& rule : schema.rules()) rows.push_back({margin + "rule", "", "", "", rule.description});
}

}  // namespace

ConfigNode ParamSchema::Resolve(const ConfigNode& node, const std::string& path_prefix,
                                const ComponentResolver* resolver, util::Diagnostics& diagnostics) const {
  return Validator(resolver, diagnostics).Map(*this, node, path_prefix);
}

std::string ParamSchema::Describe(int indent) const {
  const std::string margin(static_cast<std::size_t>(std::max(indent, 0)), ' ');
  std::vector<DescribeRow> rows;
  CollectRows(*this, 0, rows);
  if (rows.empty()) return margin + "(no parameters)\n";
  std::size_t widths[4] = {0, 0, 0, 0};
  for (const DescribeRow& row : rows) {
    widths[0] = std::max(widths[0], row.name.size());
    widths[1] = std::max(widths[1], row.type.size());
    widths[2] = std::max(widths[2], row.default_text.size());
    widths[3] = std::max(widths[3], row.range.size());
  }
  std::string out;
  for (const DescribeRow& row : rows) {
    std::string line = margin;
    const std::string* cells[4] = {&row.name, &row.type, &row.default_text, &row.range};
    for (std::size_t c = 0; c < 4; ++c) {
      line += *cells[c];
      // Empty columns (no range anywhere, ...) take no room.
      if (widths[c] > 0) line += std::string(widths[c] - cells[c]->size() + 2, ' ');
    }
    line += row.help;
    while (!line.empty() && line.back() == ' ') line.pop_back();
    out += line + "\n";
  }
  return out;
}

}  // namespace posevote::config
