// ConfigNode -> YAML text: the block-style emitter of `posevote dump-config` and the flow style
// of messages and `posevote plugins --params`.
#include <algorithm>
#include <cctype>
#include <string>
#include <string_view>

#include "posevote/config/node.h"
#include "yaml_internal.h"

namespace posevote::config {

namespace {

using internal::IsNullWord;

// The longest key written as an implicit "KEY:" (YAML 1.2 §7.4.2: an implicit key is at most 1024
// Unicode characters; counted here in bytes, with the quotes, to stay safely below).
constexpr std::size_t kMaxImplicitKeyChars = 1000;

// True when `text` written without quotes is read back as the same plain scalar.
bool IsPlainSafe(std::string_view text, bool in_flow) {
  if (text.empty() || text.front() == ' ' || text.back() == ' ') return false;
  for (const char c : text) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return false;
  }
  if (std::string_view("[]{},#&*!|>'\"%@`?:").find(text.front()) != std::string_view::npos) return false;
  // A document that starts with a byte >= 0x80 may read as a byte-order mark (FE FF, FF FE,
  // EF BB BF): yaml-cpp would decode the whole stream as UTF-16 or drop the bytes.
  if (static_cast<unsigned char>(text.front()) >= 0x80) return false;
  if (text.front() == '-' && (text.size() == 1 || text[1] == ' ')) return false;
  if (text.starts_with("---") || text.starts_with("...")) return false;
  if (text.find(": ") != std::string_view::npos || text.find(" #") != std::string_view::npos || text.back() == ':') {
    return false;
  }
  // yaml-cpp 0.7 also stops a flow plain scalar at any '?'.
  return !in_flow || text.find_first_of(",[]{}:#?") == std::string_view::npos;
}

// True when a plain scalar with this text would be typed (number, bool, null) by this module or by
// another YAML reader, so that a quoted string with this text must stay quoted.
bool ReadsTyped(std::string_view text) {
  const ConfigNode plain = ConfigNode::Scalar(std::string(text));
  if (IsNullWord(text) || plain.AsFloat() || plain.AsBool()) return true;
  // Numbers in other notations (0x1F, .5, -.inf, 1_000, 12:30) and the YAML 1.1 words y/n.
  const std::size_t digit = (text.front() == '-' || text.front() == '+' || text.front() == '.') ? 1 : 0;
  if (digit < text.size() && ((text[digit] >= '0' && text[digit] <= '9') || text[digit] == '.')) return true;
  std::string lower(text);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return lower == "y" || lower == "n" || lower == ".inf" || lower == "-.inf" || lower == "+.inf" || lower == ".nan";
}

std::string DoubleQuoted(std::string_view text) {
  std::string out = "\"";
  for (const char c : text) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '\t') {
      out += "\\t";
    } else if (u < 0x20 || u == 0x7f) {
      static constexpr char kHex[] = "0123456789abcdef";
      out += "\\x";
      out += kHex[u >> 4];
      out += kHex[u & 0xf];
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string ScalarText(const ConfigNode& node, bool in_flow) {
  const std::string& text = node.scalar();
  const bool plain = IsPlainSafe(text, in_flow) && !IsNullWord(text) && !(node.quoted() && ReadsTyped(text));
  return plain ? text : DoubleQuoted(text);
}

std::string KeyText(std::string_view key, bool in_flow) {
  return IsPlainSafe(key, in_flow) && !IsNullWord(key) ? std::string(key) : DoubleQuoted(key);
}

void EmitFlow(const ConfigNode& node, std::string& out) {
  switch (node.type()) {
    case ConfigNode::Type::kNull:
      out += "null";
      return;
    case ConfigNode::Type::kScalar:
      out += ScalarText(node, /*in_flow=*/true);
      return;
    case ConfigNode::Type::kSequence:
      out += '[';
      for (std::size_t i = 0; i < node.items().size(); ++i) {
        if (i > 0) out += ", ";
        EmitFlow(node.items()[i], out);
      }
      out += ']';
      return;
    case ConfigNode::Type::kMap:
      out += '{';
      for (std::size_t i = 0; i < node.entries().size(); ++i) {
        if (i > 0) out += ", ";
        out += KeyText(node.entries()[i].key, /*in_flow=*/true) + ": ";
        EmitFlow(node.entries()[i].value, out);
      }
      out += '}';
      return;
  }
}

// Nodes written on one line in block output: scalars, nulls, empty collections and sequences of scalars.
bool IsFlowValue(const ConfigNode& node) {
  if (node.is_map()) return node.entries().empty();
  if (!node.is_sequence()) return true;
  return std::all_of(node.items().begin(), node.items().end(),
                     [](const ConfigNode& item) { return item.is_scalar() || item.is_null(); });
}

void EmitBlock(const ConfigNode& node, int indent, bool first_line_started, std::string& out);

// Writes a value after "key:" or "- " (`after_dash`), then a newline.
void EmitValue(const ConfigNode& value, int indent, bool after_dash, std::string& out) {
  if (IsFlowValue(value)) {
    if (!after_dash) out += ' ';
    EmitFlow(value, out);
    out += '\n';
  } else if (after_dash) {
    EmitBlock(value, indent + 2, /*first_line_started=*/true, out);
  } else {
    out += '\n';
    EmitBlock(value, indent + 2, /*first_line_started=*/false, out);
  }
}

// A non-empty map or block sequence, its lines indented by `indent`; with `first_line_started`
// its first line continues a "- " already written.
void EmitBlock(const ConfigNode& node, int indent, bool first_line_started, std::string& out) {
  const std::string spaces(static_cast<std::size_t>(indent), ' ');
  if (node.is_map()) {
    for (std::size_t i = 0; i < node.entries().size(); ++i) {
      if (i > 0 || !first_line_started) out += spaces;
      const std::string key = KeyText(node.entries()[i].key, /*in_flow=*/false);
      if (key.size() > kMaxImplicitKeyChars) {
        // YAML limits an implicit key to 1024 characters (yaml-cpp refuses a longer one with
        // "illegal map value"): a longer key is written as an explicit "? KEY" line, then ":".
        out += "? " + key + "\n" + spaces + ":";
      } else {
        out += key + ":";
      }
      EmitValue(node.entries()[i].value, indent, /*after_dash=*/false, out);
    }
    return;
  }
  for (std::size_t i = 0; i < node.items().size(); ++i) {
    if (i > 0 || !first_line_started) out += spaces;
    out += "- ";
    EmitValue(node.items()[i], indent, /*after_dash=*/true, out);
  }
}


}  // namespace

std::string EmitYamlInline(const ConfigNode& node) {
  std::string out;
  EmitFlow(node, out);
  return out;
}

std::string EmitYaml(const ConfigNode& node) {
  std::string out;
  if (IsFlowValue(node)) {
    EmitFlow(node, out);
    out += '\n';
  } else {
    EmitBlock(node, 0, /*first_line_started=*/false, out);
  }
  return out;
}

}  // namespace posevote::config
