// ParamSchema bookkeeping and the C++ value <-> ConfigNode conversions. Validation
// (Resolve) and documentation (Describe) are in resolve.cc.
#include "posevote/config/schema.h"

#include <charconv>
#include <cstdio>

namespace posevote::config {

std::string_view ParamTypeName(ParamType type) {
  switch (type) {
    case ParamType::kBool: return "bool";
    case ParamType::kInt: return "int";
    case ParamType::kFloat: return "float";
    case ParamType::kString: return "string";
    case ParamType::kEnum: return "enum";
    case ParamType::kIntList: return "list of int";
    case ParamType::kFloatList: return "list of float";
    case ParamType::kStringList: return "list of string";
    case ParamType::kMap: return "map";
    case ParamType::kComponent: return "component";
    case ParamType::kComponentList: return "list of component";
  }
  return "?";
}

ParamSpec& ParamSchema::Add(ParamSpec spec) {
  PV_CHECK_MSG(Find(spec.name) == nullptr, "duplicate parameter '" << spec.name << "' in a schema");
  specs_.push_back(std::move(spec));
  return specs_.back();
}

const ParamSpec* ParamSchema::Find(std::string_view name) const {
  for (const ParamSpec& s : specs_) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

std::vector<std::string> ParamSchema::Names() const {
  std::vector<std::string> names;
  for (const ParamSpec& s : specs_) names.push_back(s.name);
  return names;
}

void ParamSchema::AddRule(ParamRule rule) {
  PV_CHECK_MSG(!rule.params.empty(), "rule '" << rule.description << "' names no params");
  for (const std::string& name : rule.params) {
    PV_CHECK_MSG(Find(name) != nullptr, "rule '" << rule.description << "' names '" << name << "', not a param of its schema");
  }
  rules_.push_back(std::move(rule));
}

ConfigNode ParamSchema::WithDefaults(const ConfigNode& params) const {
  ConfigNode out = params.is_map() ? params : ConfigNode::Map();
  for (const ParamSpec& spec : specs_) {
    if (out.Find(spec.name) == nullptr) out.Set(spec.name, spec.default_value);
  }
  return out;
}

util::Status ErrorsToStatus(const util::Diagnostics& diagnostics) {
  if (!diagnostics.has_errors()) return util::Status::Ok();
  std::string message;
  for (const util::Diagnostic& entry : diagnostics.entries()) {
    if (entry.severity != util::Severity::kError) continue;
    if (!message.empty()) message += "\n";
    message += entry.mark.file.empty() ? (entry.path.empty() ? "" : entry.path + ": ") + entry.message : entry.ToString();
  }
  return util::InvalidArgument(message);
}

const ComponentResolver& UncheckedComponents() {
  class Unchecked final : public ComponentResolver {
   public:
    Unchecked() { any_.allow_unknown_keys = true; }
    const ParamSchema* FindSchema(const std::string& /*kind*/, const std::string& /*key*/,
                                  const util::SourceMark& /*mark*/, const std::string& /*path*/,
                                  util::Diagnostics& /*diagnostics*/) const override {
      return &any_;
    }

   private:
    ParamSchema any_;
  };
  static const Unchecked resolver;
  return resolver;
}

namespace detail {

namespace {
// Shortest text that reads back as the same double (so dump-config round-trips).
std::string FormatDouble(double v) {
  char buffer[64];
  auto [end, ec] = std::to_chars(buffer, buffer + sizeof(buffer), v);
  PV_CHECK(ec == std::errc());
  std::string s(buffer, end);
  // Keep floats recognisable as floats: "1" -> "1.0".
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}
template <typename T>
ConfigNode ListToNode(const std::vector<T>& values) {
  ConfigNode seq = ConfigNode::Sequence();
  for (const T& v : values) seq.Append(ToNode(v));
  return seq;
}
template <typename T>
void ListFromNode(const ConfigNode& n, std::vector<T>& out) {
  PV_CHECK(n.is_sequence());
  out.clear();
  for (const ConfigNode& item : n.items()) {
    T v{};
    FromNode(item, v);
    out.push_back(std::move(v));
  }
}
}  // namespace

ConfigNode ToNode(bool v) { return ConfigNode::Scalar(v ? "true" : "false"); }
ConfigNode ToNode(std::int64_t v) { return ConfigNode::Scalar(std::to_string(v)); }
ConfigNode ToNode(int v) { return ConfigNode::Scalar(std::to_string(v)); }
ConfigNode ToNode(double v) { return ConfigNode::Scalar(FormatDouble(v)); }
ConfigNode ToNode(float v) { return ConfigNode::Scalar(FormatDouble(static_cast<double>(v))); }
ConfigNode ToNode(const std::string& v) { return ConfigNode::Scalar(v, {}, /*quoted=*/true); }
ConfigNode ToNode(const std::vector<int>& v) { return ListToNode(v); }
ConfigNode ToNode(const std::vector<double>& v) { return ListToNode(v); }
ConfigNode ToNode(const std::vector<std::string>& v) { return ListToNode(v); }
ConfigNode ToNode(const ComponentConfig& v) {
  ConfigNode map = ConfigNode::Map(v.mark);
  map.Set("type", ConfigNode::Scalar(v.type));
  map.Set("params", v.params.is_null() ? ConfigNode::Map() : v.params);
  if (v.extra.is_map()) {
    for (const auto& e : v.extra.entries()) map.Set(e.key, e.value, e.key_mark);
  }
  return map;
}
ConfigNode ToNode(const std::vector<ComponentConfig>& v) { return ListToNode(v); }

void FromNode(const ConfigNode& n, bool& v) {
  auto b = n.AsBool();
  PV_CHECK_MSG(b.has_value(), "not a bool: " << n.mark().ToString());
  v = *b;
}
void FromNode(const ConfigNode& n, std::int64_t& v) {
  auto i = n.AsInt();
  PV_CHECK_MSG(i.has_value(), "not an int: " << n.mark().ToString());
  v = *i;
}
void FromNode(const ConfigNode& n, int& v) {
  std::int64_t wide = 0;
  FromNode(n, wide);
  v = static_cast<int>(wide);
}
void FromNode(const ConfigNode& n, double& v) {
  auto f = n.AsFloat();
  PV_CHECK_MSG(f.has_value(), "not a float: " << n.mark().ToString());
  v = *f;
}
void FromNode(const ConfigNode& n, float& v) {
  double wide = 0;
  FromNode(n, wide);
  v = static_cast<float>(wide);
}
void FromNode(const ConfigNode& n, std::string& v) { v = n.scalar(); }
void FromNode(const ConfigNode& n, std::vector<int>& v) { ListFromNode(n, v); }
void FromNode(const ConfigNode& n, std::vector<double>& v) { ListFromNode(n, v); }
void FromNode(const ConfigNode& n, std::vector<std::string>& v) { ListFromNode(n, v); }
void FromNode(const ConfigNode& n, ComponentConfig& v) {
  PV_CHECK_MSG(n.is_map(), "component is not a map: " << n.mark().ToString());
  v = ComponentConfig{};
  v.mark = n.mark();
  v.extra = ConfigNode::Map();
  for (const auto& e : n.entries()) {
    if (e.key == "type") {
      v.type = e.value.scalar();
    } else if (e.key == "params") {
      v.params = e.value;
    } else {
      v.extra.Set(e.key, e.value, e.key_mark);
    }
  }
}
void FromNode(const ConfigNode& n, std::vector<ComponentConfig>& v) { ListFromNode(n, v); }

}  // namespace detail
}  // namespace posevote::config
