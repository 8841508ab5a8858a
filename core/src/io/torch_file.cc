// The torch.save reader (torch_file.h): zip and legacy containers, the pickle machine, tensor
// records. The layouts it relies on are written down in docs/network.md, "Checkpoint files".
#include "posevote/io/torch_file.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <unordered_map>

#include "text_file.h"
#include "zip.h"
#include "posevote/util/strings.h"

namespace posevote::io {

namespace {
// Named, so that the unity build's other io files never meet these helpers' names.
namespace tfile {

using Kind = PickleValue::Kind;

struct DTypeInfo {
  TorchDType dtype;
  std::string_view name;
  std::string_view storage;  // torch.<storage>
  int size;
  int swap_unit;  // bytes swapped together for a big-endian file
};
constexpr std::array kDTypes = {
    DTypeInfo{TorchDType::kFloat32, "float32", "FloatStorage", 4, 4},
    DTypeInfo{TorchDType::kFloat64, "float64", "DoubleStorage", 8, 8},
    DTypeInfo{TorchDType::kFloat16, "float16", "HalfStorage", 2, 2},
    DTypeInfo{TorchDType::kBFloat16, "bfloat16", "BFloat16Storage", 2, 2},
    DTypeInfo{TorchDType::kInt8, "int8", "CharStorage", 1, 1},
    DTypeInfo{TorchDType::kInt16, "int16", "ShortStorage", 2, 2},
    DTypeInfo{TorchDType::kInt32, "int32", "IntStorage", 4, 4},
    DTypeInfo{TorchDType::kInt64, "int64", "LongStorage", 8, 8},
    DTypeInfo{TorchDType::kUInt8, "uint8", "ByteStorage", 1, 1},
    DTypeInfo{TorchDType::kBool, "bool", "BoolStorage", 1, 1},
    DTypeInfo{TorchDType::kComplex64, "complex64", "ComplexFloatStorage", 8, 4},
    DTypeInfo{TorchDType::kComplex128, "complex128", "ComplexDoubleStorage", 16, 8},
};

const DTypeInfo& Info(TorchDType dtype) {
  for (const DTypeInfo& d : kDTypes) {
    if (d.dtype == dtype) return d;
  }
  PV_CHECK_MSG(false, "unknown TorchDType");
  return kDTypes[0];
}

std::string Quote(std::string_view s, std::size_t most = 60) {
  std::string out = "'";
  for (char c : s.substr(0, most)) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      static constexpr char kHex[] = "0123456789abcdef";
      out += "\\x";
      out += kHex[(static_cast<unsigned char>(c) >> 4) & 15];
      out += kHex[static_cast<unsigned char>(c) & 15];
    } else {
      out += c;
    }
  }
  if (s.size() > most) out += "…";
  return out + "'";
}

// ---- little helpers over bytes ----------------------------------------------------------------

using internal::LoadLe;

// ---- the pickle machine -----------------------------------------------------------------------

// A persistent id resolved to a storage by the container (zip or legacy).
using PersistentLoad = std::function<util::Result<int>(const PickleValue& pid)>;

class PickleMachine {
 public:
  PickleMachine(TorchFile& file, const std::string& what, const TorchReadLimits& limits, PersistentLoad load)
      : file_(file), what_(what), limits_(limits), load_(std::move(load)) {}

  // Runs one pickle starting at data[pos]; returns the value STOP found and moves pos past it.
  util::Result<PickleValue*> Run(std::span<const std::uint8_t> data, std::size_t& pos);
  int protocol() const { return protocol_; }

 private:
  util::Status Fail(std::size_t at, const std::string& why) const {
    return util::ParseError(what_ + ": pickle byte " + std::to_string(at) + ": " + why);
  }
  util::Result<PickleValue*> New(Kind kind) {
    if (file_.values.size() >= limits_.max_values) {
      return util::InvalidArgument(what_ + ": more than " + std::to_string(limits_.max_values) +
                                   " pickle values (TorchReadLimits::max_values)");
    }
    PickleValue& v = file_.values.emplace_back();
    v.kind = kind;
    return &v;
  }
  util::Status Push(PickleValue* v) {
    if (stack_.size() >= limits_.max_values) {
      return util::InvalidArgument(what_ + ": pickle stack deeper than " + std::to_string(limits_.max_values) +
                                   " (TorchReadLimits::max_values)");
    }
    stack_.push_back(v);
    return util::Status();
  }
  util::Result<PickleValue*> Pop(std::size_t at, const char* op) {
    if (stack_.size() <= Floor()) return Fail(at, std::string(op) + " on an empty stack");
    PickleValue* v = stack_.back();
    stack_.pop_back();
    return v;
  }
  util::Result<PickleValue*> Top(std::size_t at, const char* op) {
    if (stack_.size() <= Floor()) return Fail(at, std::string(op) + " on an empty stack");
    return stack_.back();
  }
  std::size_t Floor() const { return marks_.empty() ? 0 : marks_.back(); }
  // Values copied between containers, bounded like the values themselves (a pickle that copies
  // one large memoised list many times would otherwise take quadratic time).
  util::Status Charge(std::size_t copied) {
    copied_ += copied;
    if (copied_ > 4 * limits_.max_values) {
      return util::InvalidArgument(what_ + ": the pickle copies more than " + std::to_string(4 * limits_.max_values) +
                                   " values between containers (4 × TorchReadLimits::max_values)");
    }
    return util::Status();
  }
  // The values above the last MARK, which is removed.
  util::Result<std::vector<PickleValue*>> PopMark(std::size_t at, const char* op) {
    if (marks_.empty()) return Fail(at, std::string(op) + " without a MARK");
    const std::size_t mark = marks_.back();
    marks_.pop_back();
    std::vector<PickleValue*> items(stack_.begin() + static_cast<std::ptrdiff_t>(mark), stack_.end());
    stack_.resize(mark);
    return items;
  }
  util::Result<PickleValue*> Int(std::int64_t value) {
    auto v = New(Kind::kInt);
    if (v.ok()) (*v)->integer = value;
    return v;
  }
  util::Result<PickleValue*> Text(Kind kind, std::string text) {
    auto v = New(kind);
    if (v.ok()) (*v)->text = std::move(text);
    return v;
  }
  util::Result<PickleValue*> Container(Kind kind, const std::vector<PickleValue*>& items) {
    auto v = New(kind);
    if (v.ok()) (*v)->items.assign(items.begin(), items.end());
    return v;
  }
  // A little-endian two's complement integer of n bytes (LONG1/LONG4).
  util::Result<PickleValue*> Long(const std::uint8_t* p, std::size_t n);
  // The text of INT / LONG (protocol 0).
  util::Result<PickleValue*> DecimalInt(std::size_t at, std::string_view text);
  util::Status SetItems(std::size_t at, PickleValue* target, const std::vector<PickleValue*>& kv, const char* op);
  util::Status Append(std::size_t at, PickleValue* target, const std::vector<PickleValue*>& items, const char* op);
  // What calling `callable` with `args` (REDUCE, NEWOBJ, INST, OBJ) makes.
  util::Result<PickleValue*> Call(std::size_t at, const PickleValue* callable, const PickleValue* args);
  util::Result<PickleValue*> RebuildTensor(std::size_t at, const std::vector<const PickleValue*>& args, bool v2);

  TorchFile& file_;
  const std::string& what_;
  const TorchReadLimits& limits_;
  PersistentLoad load_;
  std::vector<PickleValue*> stack_;
  std::vector<std::size_t> marks_;
  std::unordered_map<std::uint64_t, PickleValue*> memo_;
  std::uint64_t copied_ = 0;
  int protocol_ = 0;
};

util::Result<PickleValue*> PickleMachine::Long(const std::uint8_t* p, std::size_t n) {
  if (n == 0) return Int(0);
  if (n <= 8) {
    std::uint64_t u = LoadLe(p, static_cast<int>(n));
    if (n < 8 && (p[n - 1] & 0x80)) u |= ~std::uint64_t{0} << (8 * n);  // sign-extend
    return Int(static_cast<std::int64_t>(u));
  }
  // Larger: kept as hexadecimal text (linear time whatever the length).
  std::vector<std::uint8_t> mag(p, p + n);
  const bool negative = (mag.back() & 0x80) != 0;
  if (negative) {  // two's complement negation
    bool carry = true;
    for (std::uint8_t& b : mag) {
      b = static_cast<std::uint8_t>(~b);
      if (carry) carry = (++b == 0);
    }
  }
  while (mag.size() > 1 && mag.back() == 0) mag.pop_back();
  static constexpr char kHex[] = "0123456789abcdef";
  std::string text = negative ? "-0x" : "0x";
  bool leading = true;
  for (std::size_t i = mag.size(); i-- > 0;) {
    for (int shift : {4, 0}) {
      const int digit = (mag[i] >> shift) & 15;
      if (leading && digit == 0 && !(i == 0 && shift == 0)) continue;
      leading = false;
      text += kHex[digit];
    }
  }
  return Text(Kind::kBigInt, std::move(text));
}

util::Result<PickleValue*> PickleMachine::DecimalInt(std::size_t at, std::string_view text) {
  if (!text.empty() && text.back() == 'L') text.remove_suffix(1);
  if (auto v = internal::ParseInt(text)) return Int(*v);
  std::string_view digits = text;
  if (!digits.empty() && (digits[0] == '-' || digits[0] == '+')) digits.remove_prefix(1);
  if (digits.empty() || digits.find_first_not_of("0123456789") != std::string_view::npos) {
    return Fail(at, "integer text " + Quote(text) + " is not a number");
  }
  // Larger than int64: the decimal text itself, bounded like any other string.
  return Text(Kind::kBigInt, std::string(text));
}

util::Status PickleMachine::SetItems(std::size_t at, PickleValue* target, const std::vector<PickleValue*>& kv,
                                     const char* op) {
  if (kv.size() % 2 != 0) return Fail(at, std::string(op) + " with an odd number of values");
  if (target->kind != Kind::kDict && target->kind != Kind::kObject) {
    return Fail(at, std::string(op) + " on a " + std::string(target->KindName()) + " (expected a dict)");
  }
  // A repeated key (which no Python dict writes) is kept twice; Find returns the last, as Python would.
  for (std::size_t i = 0; i < kv.size(); i += 2) target->entries.emplace_back(kv[i], kv[i + 1]);
  return util::Status();
}

util::Status PickleMachine::Append(std::size_t at, PickleValue* target, const std::vector<PickleValue*>& items,
                                   const char* op) {
  if (target->kind != Kind::kList && target->kind != Kind::kObject && target->kind != Kind::kSet) {
    return Fail(at, std::string(op) + " on a " + std::string(target->KindName()) + " (expected a list)");
  }
  target->items.insert(target->items.end(), items.begin(), items.end());
  return util::Status();
}

util::Result<PickleValue*> PickleMachine::RebuildTensor(std::size_t at, const std::vector<const PickleValue*>& args,
                                                        bool v2) {
  if (args.size() < 4) return Fail(at, "tensor record with " + std::to_string(args.size()) + " arguments (expected 4 or more)");
  if (args[0]->kind != Kind::kStorage) {
    return Fail(at, "tensor record whose storage is a " + std::string(args[0]->KindName()));
  }
  if (args[1]->kind != Kind::kInt) return Fail(at, "tensor record whose storage offset is not an int");
  TorchTensor t;
  t.storage = args[0]->index;
  t.dtype = file_.storages[static_cast<std::size_t>(t.storage)].dtype;
  t.offset = args[1]->integer;
  for (int which : {2, 3}) {
    const PickleValue* dims = args[static_cast<std::size_t>(which)];
    if (dims->kind != Kind::kTuple && dims->kind != Kind::kList) {
      return Fail(at, std::string("tensor record whose ") + (which == 2 ? "size" : "stride") + " is not a tuple");
    }
    std::vector<std::int64_t>& out = which == 2 ? t.shape : t.strides;
    for (const PickleValue* d : dims->items) {
      if (d->kind != Kind::kInt) return Fail(at, "tensor record with a dimension that is not an int");
      out.push_back(d->integer);
    }
  }
  if (t.shape.size() != t.strides.size()) {
    return Fail(at, "tensor record with " + std::to_string(t.shape.size()) + " sizes but " +
                        std::to_string(t.strides.size()) + " strides");
  }
  if (v2 && args.size() > 4 && args[4]->kind == Kind::kBool) t.requires_grad = args[4]->boolean;
  auto v = New(Kind::kTensor);
  if (!v.ok()) return v;
  (*v)->index = static_cast<int>(file_.tensors.size());
  file_.tensors.push_back(std::move(t));
  return v;
}

util::Result<PickleValue*> PickleMachine::Call(std::size_t at, const PickleValue* callable, const PickleValue* args) {
  const std::string name = callable->kind == Kind::kGlobal ? callable->text : "";
  // The arguments by reference: a pickle may call with one large memoised tuple many times.
  static const std::vector<const PickleValue*> kNoArgs;
  const std::vector<const PickleValue*>& a =
      (args->kind == Kind::kTuple || args->kind == Kind::kList) ? args->items : kNoArgs;
  if (name == "torch._utils._rebuild_tensor_v2" || name == "torch._utils._rebuild_tensor") {
    return RebuildTensor(at, a, name.ends_with("_v2"));
  }
  if (name == "torch._utils._rebuild_parameter" || name == "torch._utils._rebuild_parameter_with_state") {
    if (a.empty() || a[0]->kind != Kind::kTensor) return Fail(at, name + " of something that is not a tensor");
    TorchTensor t = file_.tensors[static_cast<std::size_t>(a[0]->index)];
    t.parameter = true;
    if (a.size() > 1 && a[1]->kind == Kind::kBool) t.requires_grad = a[1]->boolean;
    auto v = New(Kind::kTensor);
    if (!v.ok()) return v;
    (*v)->index = static_cast<int>(file_.tensors.size());
    file_.tensors.push_back(std::move(t));
    return v;
  }
  if (name == "torch._tensor._rebuild_from_type_v2" || name == "torch._utils._rebuild_from_type") {
    // (func, type, args, state): the tensor func(*args) makes; the subclass is not needed.
    if (a.size() >= 3 && a[0]->kind == Kind::kGlobal && a[0]->text != name) return Call(at, a[0], a[2]);
  }
  if (name == "collections.OrderedDict" || name == "builtins.dict" || name == "__builtin__.dict") {
    auto v = New(Kind::kDict);
    if (!v.ok()) return v;
    if (!a.empty() && (a[0]->kind == Kind::kList || a[0]->kind == Kind::kTuple)) {
      for (const PickleValue* pair : a[0]->items) {
        if ((pair->kind != Kind::kTuple && pair->kind != Kind::kList) || pair->items.size() != 2) {
          return Fail(at, name + " of an item that is not a (key, value) pair");
        }
        (*v)->entries.emplace_back(pair->items[0], pair->items[1]);
      }
      PV_RETURN_IF_ERROR(Charge(a[0]->items.size()));
    }
    return v;
  }
  if (name == "builtins.set" || name == "builtins.frozenset" || name == "__builtin__.set" ||
      name == "__builtin__.frozenset") {
    auto v = New(Kind::kSet);
    if (!v.ok()) return v;
    if (!a.empty() && (a[0]->kind == Kind::kList || a[0]->kind == Kind::kTuple || a[0]->kind == Kind::kSet)) {
      PV_RETURN_IF_ERROR(Charge(a[0]->items.size()));
      (*v)->items = a[0]->items;
    }
    return v;
  }
  if ((name == "_codecs.encode" || name == "builtins.bytearray" || name == "__builtin__.bytearray") && !a.empty() &&
      (a[0]->kind == Kind::kString || a[0]->kind == Kind::kBytes)) {
    // Protocol 2's bytes: encode(text, 'latin1'); text holds code points < 256 as UTF-8.
    std::string bytes;
    if (a[0]->kind == Kind::kBytes) {
      bytes = a[0]->text;
    } else {
      const std::string& s = a[0]->text;
      for (std::size_t i = 0; i < s.size(); ++i) {
        const auto c = static_cast<unsigned char>(s[i]);
        if (c < 0x80) {
          bytes += static_cast<char>(c);
        } else if ((c & 0xE0) == 0xC0 && i + 1 < s.size() && c <= 0xC3) {
          bytes += static_cast<char>(((c & 0x03) << 6) | (static_cast<unsigned char>(s[i + 1]) & 0x3F));
          ++i;
        } else {
          return Fail(at, name + " of text that is not latin-1");
        }
      }
    }
    return Text(Kind::kBytes, std::move(bytes));
  }
  if (name == "torch.jit._pickle.restore_type_tag" && !a.empty()) return const_cast<PickleValue*>(a[0]);
  if ((name == "torch.jit._pickle.build_intlist" || name == "torch.jit._pickle.build_doublelist" ||
       name == "torch.jit._pickle.build_boollist" || name == "torch.jit._pickle.build_tensorlist") &&
      !a.empty() && a[0]->kind == Kind::kList) {
    return const_cast<PickleValue*>(a[0]);
  }
  // Anything else: an opaque object, recorded and never run.
  auto v = New(Kind::kObject);
  if (!v.ok()) return v;
  (*v)->text = name.empty() ? std::string("(") + std::string(callable->KindName()) + ")" : name;
  (*v)->items.push_back(args);
  return v;
}

// Python's raw-unicode-escape / string-escape text of protocol 0 as UTF-8 (\uXXXX, \UXXXXXXXX,
// \xXX, \\ and the usual one-letter escapes; anything else kept).
void AppendUtf8(std::string& out, std::uint32_t cp) {
  if (cp < 0x80) {
    out += static_cast<char>(cp);
  } else if (cp < 0x800) {
    out += static_cast<char>(0xC0 | (cp >> 6));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else if (cp < 0x10000) {
    out += static_cast<char>(0xE0 | (cp >> 12));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else {
    out += static_cast<char>(0xF0 | ((cp >> 18) & 0x07));
    out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  }
}

std::optional<std::string> Unescape(std::string_view s, bool raw_unicode) {
  std::string out;
  auto hex = [&](std::size_t at, int n) -> std::optional<std::uint32_t> {
    if (at + static_cast<std::size_t>(n) > s.size()) return std::nullopt;
    std::uint32_t v = 0;
    for (int i = 0; i < n; ++i) {
      const char c = s[at + static_cast<std::size_t>(i)];
      int d = c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
      if (d < 0) return std::nullopt;
      v = v * 16 + static_cast<std::uint32_t>(d);
    }
    return v;
  };
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '\\' || i + 1 >= s.size()) {
      if (raw_unicode) {
        AppendUtf8(out, static_cast<unsigned char>(s[i]));
      } else {
        out += s[i];
      }
      continue;
    }
    const char e = s[i + 1];
    if (e == 'u' || e == 'U') {
      const int n = e == 'u' ? 4 : 8;
      auto cp = hex(i + 2, n);
      if (!cp || *cp > 0x10FFFF) return std::nullopt;
      AppendUtf8(out, *cp);
      i += 1 + static_cast<std::size_t>(n);
    } else if (raw_unicode) {
      out += '\\';
    } else if (e == 'x') {
      auto v = hex(i + 2, 2);
      if (!v) return std::nullopt;
      out += static_cast<char>(*v);
      i += 3;
    } else {
      static constexpr std::string_view kFrom = "\\'\"abfnrtv";
      static constexpr std::string_view kTo = "\\'\"\a\b\f\n\r\t\v";
      const std::size_t k = kFrom.find(e);
      if (k == std::string_view::npos) {
        out += '\\';
        continue;
      }
      out += kTo[k];
      ++i;
    }
  }
  return out;
}

util::Result<PickleValue*> PickleMachine::Run(std::span<const std::uint8_t> data, std::size_t& pos) {
  stack_.clear();
  marks_.clear();
  memo_.clear();
  copied_ = 0;
  protocol_ = 0;
  const std::size_t end = data.size();
  auto need = [&](std::size_t at, std::size_t n) -> util::Status {
    if (n > end - pos) return Fail(at, "truncated (needs " + std::to_string(n) + " more bytes)");
    return util::Status();
  };
  auto line = [&](std::size_t at) -> util::Result<std::string_view> {
    const auto* begin = data.data() + pos;
    const auto* nl = static_cast<const std::uint8_t*>(std::memchr(begin, '\n', end - pos));
    if (nl == nullptr) return Fail(at, "truncated (a text argument without its newline)");
    std::string_view text(reinterpret_cast<const char*>(begin), static_cast<std::size_t>(nl - begin));
    pos += text.size() + 1;
    return text;
  };
  auto bytes_arg = [&](std::size_t at, std::uint64_t n) -> util::Result<std::string> {
    if (n > end - pos) return Fail(at, "truncated (a " + std::to_string(n) + "-byte argument past the end)");
    std::string s(reinterpret_cast<const char*>(data.data() + pos), static_cast<std::size_t>(n));
    pos += static_cast<std::size_t>(n);
    return s;
  };
  auto uint_arg = [&](std::size_t at, int n) -> util::Result<std::uint64_t> {
    PV_RETURN_IF_ERROR(need(at, static_cast<std::size_t>(n)));
    const std::uint64_t v = LoadLe(data.data() + pos, n);
    pos += static_cast<std::size_t>(n);
    return v;
  };
  auto memo_get = [&](std::size_t at, std::uint64_t key) -> util::Status {
    auto it = memo_.find(key);
    if (it == memo_.end()) return Fail(at, "memo reference " + std::to_string(key) + " to nothing");
    return Push(it->second);
  };
  auto memo_put = [&](std::size_t at, std::uint64_t key) -> util::Status {
    auto top = Top(at, "PUT");
    if (!top.ok()) return top.status();
    if (memo_.size() >= limits_.max_values && !memo_.count(key)) {
      return util::InvalidArgument(what_ + ": more than " + std::to_string(limits_.max_values) +
                                   " memo entries (TorchReadLimits::max_values)");
    }
    memo_[key] = *top;
    return util::Status();
  };
  auto push_new = [&](util::Result<PickleValue*> v) -> util::Status {
    if (!v.ok()) return v.status();
    return Push(*v);
  };

  while (true) {
    const std::size_t at = pos;
    if (pos >= end) return Fail(at, "truncated (no STOP opcode)");
    const std::uint8_t op = data[pos++];
    switch (op) {
      case 0x80: {  // PROTO
        auto v = uint_arg(at, 1);
        if (!v.ok()) return v.status();
        if (*v > 5) return Fail(at, "pickle protocol " + std::to_string(*v) + " (this reader knows 0 to 5)");
        if (protocol_ == 0) protocol_ = static_cast<int>(*v);
        break;
      }
      case 0x95: {  // FRAME: framing only
        auto v = uint_arg(at, 8);
        if (!v.ok()) return v.status();
        if (*v > end - pos) return Fail(at, "truncated (a frame of " + std::to_string(*v) + " bytes past the end)");
        break;
      }
      case '.': {  // STOP
        auto v = Pop(at, "STOP");
        if (!v.ok()) return v.status();
        return *v;
      }
      case '(':  // MARK
        if (marks_.size() >= limits_.max_values) {
          return util::InvalidArgument(what_ + ": more than " + std::to_string(limits_.max_values) + " open MARKs");
        }
        marks_.push_back(stack_.size());
        break;
      case '0': {  // POP
        if (stack_.size() > Floor()) {
          stack_.pop_back();
        } else if (!marks_.empty()) {  // Python pops the mark when the stack above it is empty
          marks_.pop_back();
        } else {
          return Fail(at, "POP on an empty stack");
        }
        break;
      }
      case '1': {  // POP_MARK
        auto items = PopMark(at, "POP_MARK");
        if (!items.ok()) return items.status();
        break;
      }
      case '2': {  // DUP
        auto v = Top(at, "DUP");
        if (!v.ok()) return v.status();
        PV_RETURN_IF_ERROR(Push(*v));
        break;
      }
      case 'N':
        PV_RETURN_IF_ERROR(push_new(New(Kind::kNone)));
        break;
      case 0x88:  // NEWTRUE
      case 0x89: {  // NEWFALSE
        auto v = New(Kind::kBool);
        if (!v.ok()) return v.status();
        (*v)->boolean = op == 0x88;
        PV_RETURN_IF_ERROR(Push(*v));
        break;
      }
      case 'J': {  // BININT
        auto v = uint_arg(at, 4);
        if (!v.ok()) return v.status();
        PV_RETURN_IF_ERROR(push_new(Int(static_cast<std::int32_t>(static_cast<std::uint32_t>(*v)))));
        break;
      }
      case 'K':  // BININT1
      case 'M': {  // BININT2
        auto v = uint_arg(at, op == 'K' ? 1 : 2);
        if (!v.ok()) return v.status();
        PV_RETURN_IF_ERROR(push_new(Int(static_cast<std::int64_t>(*v))));
        break;
      }
      case 0x8a:  // LONG1
      case 0x8b: {  // LONG4
        auto n = uint_arg(at, op == 0x8a ? 1 : 4);
        if (!n.ok()) return n.status();
        if (op == 0x8b && (*n >> 31) != 0) return Fail(at, "LONG4 with a negative length");
        PV_RETURN_IF_ERROR(need(at, static_cast<std::size_t>(*n)));
        auto v = Long(data.data() + pos, static_cast<std::size_t>(*n));
        pos += static_cast<std::size_t>(*n);
        PV_RETURN_IF_ERROR(push_new(v));
        break;
      }
      case 'I':  // INT
      case 'L': {  // LONG
        auto text = line(at);
        if (!text.ok()) return text.status();
        if (op == 'I' && (*text == "00" || *text == "01")) {
          auto v = New(Kind::kBool);
          if (!v.ok()) return v.status();
          (*v)->boolean = *text == "01";
          PV_RETURN_IF_ERROR(Push(*v));
        } else {
          PV_RETURN_IF_ERROR(push_new(DecimalInt(at, *text)));
        }
        break;
      }
      case 'F': {  // FLOAT
        auto text = line(at);
        if (!text.ok()) return text.status();
        auto d = internal::ParseDouble(*text);
        if (!d) return Fail(at, "FLOAT text " + Quote(*text) + " is not a number");
        auto v = New(Kind::kFloat);
        if (!v.ok()) return v.status();
        (*v)->real = *d;
        PV_RETURN_IF_ERROR(Push(*v));
        break;
      }
      case 'G': {  // BINFLOAT: big-endian double
        PV_RETURN_IF_ERROR(need(at, 8));
        std::uint64_t bits = 0;
        for (int i = 0; i < 8; ++i) bits = (bits << 8) | data[pos + static_cast<std::size_t>(i)];
        pos += 8;
        double d;
        std::memcpy(&d, &bits, sizeof d);
        auto v = New(Kind::kFloat);
        if (!v.ok()) return v.status();
        (*v)->real = d;
        PV_RETURN_IF_ERROR(Push(*v));
        break;
      }
      case 'S': {  // STRING: a quoted Python 2 str
        auto text = line(at);
        if (!text.ok()) return text.status();
        std::string_view t = *text;
        if (t.size() < 2 || (t.front() != '\'' && t.front() != '"') || t.back() != t.front()) {
          return Fail(at, "STRING argument is not quoted");
        }
        auto s = Unescape(t.substr(1, t.size() - 2), false);
        if (!s) return Fail(at, "STRING argument has a bad escape");
        PV_RETURN_IF_ERROR(push_new(Text(Kind::kString, std::move(*s))));
        break;
      }
      case 'V': {  // UNICODE: raw-unicode-escape text
        auto text = line(at);
        if (!text.ok()) return text.status();
        auto s = Unescape(*text, true);
        if (!s) return Fail(at, "UNICODE argument has a bad escape");
        PV_RETURN_IF_ERROR(push_new(Text(Kind::kString, std::move(*s))));
        break;
      }
      case 'T':  // BINSTRING
      case 'U':  // SHORT_BINSTRING
      case 'X':  // BINUNICODE
      case 0x8c:  // SHORT_BINUNICODE
      case 0x8d:  // BINUNICODE8
      case 'B':  // BINBYTES
      case 'C':  // SHORT_BINBYTES
      case 0x8e:  // BINBYTES8
      case 0x96: {  // BYTEARRAY8
        const int width = (op == 'U' || op == 0x8c || op == 'C') ? 1 : (op == 0x8d || op == 0x8e || op == 0x96) ? 8 : 4;
        auto n = uint_arg(at, width);
        if (!n.ok()) return n.status();
        if (op == 'T' && (*n >> 31) != 0) return Fail(at, "BINSTRING with a negative length");
        auto s = bytes_arg(at, *n);
        if (!s.ok()) return s.status();
        const bool is_text = op == 'T' || op == 'U' || op == 'X' || op == 0x8c || op == 0x8d;
        PV_RETURN_IF_ERROR(push_new(Text(is_text ? Kind::kString : Kind::kBytes, std::move(*s))));
        break;
      }
      case ')':
        PV_RETURN_IF_ERROR(push_new(New(Kind::kTuple)));
        break;
      case ']':
        PV_RETURN_IF_ERROR(push_new(New(Kind::kList)));
        break;
      case '}':
        PV_RETURN_IF_ERROR(push_new(New(Kind::kDict)));
        break;
      case 0x8f:  // EMPTY_SET
        PV_RETURN_IF_ERROR(push_new(New(Kind::kSet)));
        break;
      case 't':  // TUPLE
      case 'l':  // LIST
      case 0x91: {  // FROZENSET
        auto items = PopMark(at, op == 't' ? "TUPLE" : op == 'l' ? "LIST" : "FROZENSET");
        if (!items.ok()) return items.status();
        PV_RETURN_IF_ERROR(push_new(Container(op == 't' ? Kind::kTuple : op == 'l' ? Kind::kList : Kind::kSet, *items)));
        break;
      }
      case 0x85:  // TUPLE1
      case 0x86:  // TUPLE2
      case 0x87: {  // TUPLE3
        const std::size_t n = op - 0x84u;
        if (stack_.size() < Floor() + n) return Fail(at, "TUPLE" + std::to_string(n) + " on a stack of fewer values");
        std::vector<PickleValue*> items(stack_.end() - static_cast<std::ptrdiff_t>(n), stack_.end());
        stack_.resize(stack_.size() - n);
        PV_RETURN_IF_ERROR(push_new(Container(Kind::kTuple, items)));
        break;
      }
      case 'd': {  // DICT
        auto items = PopMark(at, "DICT");
        if (!items.ok()) return items.status();
        auto v = New(Kind::kDict);
        if (!v.ok()) return v.status();
        PV_RETURN_IF_ERROR(SetItems(at, *v, *items, "DICT"));
        PV_RETURN_IF_ERROR(Push(*v));
        break;
      }
      case 'a': {  // APPEND
        auto item = Pop(at, "APPEND");
        if (!item.ok()) return item.status();
        auto target = Top(at, "APPEND");
        if (!target.ok()) return target.status();
        PV_RETURN_IF_ERROR(Append(at, *target, {*item}, "APPEND"));
        break;
      }
      case 'e':  // APPENDS
      case 0x90: {  // ADDITEMS
        const char* name = op == 'e' ? "APPENDS" : "ADDITEMS";
        auto items = PopMark(at, name);
        if (!items.ok()) return items.status();
        auto target = Top(at, name);
        if (!target.ok()) return target.status();
        if (op == 0x90 && (*target)->kind != Kind::kSet) return Fail(at, "ADDITEMS on a " + std::string((*target)->KindName()));
        PV_RETURN_IF_ERROR(Append(at, *target, *items, name));
        break;
      }
      case 's': {  // SETITEM
        auto value = Pop(at, "SETITEM");
        if (!value.ok()) return value.status();
        auto key = Pop(at, "SETITEM");
        if (!key.ok()) return key.status();
        auto target = Top(at, "SETITEM");
        if (!target.ok()) return target.status();
        PV_RETURN_IF_ERROR(SetItems(at, *target, {*key, *value}, "SETITEM"));
        break;
      }
      case 'u': {  // SETITEMS
        auto items = PopMark(at, "SETITEMS");
        if (!items.ok()) return items.status();
        auto target = Top(at, "SETITEMS");
        if (!target.ok()) return target.status();
        PV_RETURN_IF_ERROR(SetItems(at, *target, *items, "SETITEMS"));
        break;
      }
      case 'c':  // GLOBAL
      case 'i': {  // INST
        auto module = line(at);
        if (!module.ok()) return module.status();
        auto name = line(at);
        if (!name.ok()) return name.status();
        auto global = Text(Kind::kGlobal, std::string(*module) + "." + std::string(*name));
        if (!global.ok()) return global.status();
        if (op == 'c') {
          PV_RETURN_IF_ERROR(Push(*global));
        } else {
          auto items = PopMark(at, "INST");
          if (!items.ok()) return items.status();
          auto args = Container(Kind::kTuple, *items);
          if (!args.ok()) return args.status();
          PV_RETURN_IF_ERROR(push_new(Call(at, *global, *args)));
        }
        break;
      }
      case 0x93: {  // STACK_GLOBAL
        auto name = Pop(at, "STACK_GLOBAL");
        if (!name.ok()) return name.status();
        auto module = Pop(at, "STACK_GLOBAL");
        if (!module.ok()) return module.status();
        if (!(*name)->is_string() || !(*module)->is_string()) return Fail(at, "STACK_GLOBAL of values that are not str");
        PV_RETURN_IF_ERROR(push_new(Text(Kind::kGlobal, (*module)->text + "." + (*name)->text)));
        break;
      }
      case 0x82:  // EXT1
      case 0x83:  // EXT2
      case 0x84: {  // EXT4
        auto code = uint_arg(at, op == 0x82 ? 1 : op == 0x83 ? 2 : 4);
        if (!code.ok()) return code.status();
        PV_RETURN_IF_ERROR(push_new(Text(Kind::kGlobal, "copyreg.extension_" + std::to_string(*code))));
        break;
      }
      case 'o': {  // OBJ: MARK cls args... OBJ
        auto items = PopMark(at, "OBJ");
        if (!items.ok()) return items.status();
        if (items->empty()) return Fail(at, "OBJ without a class");
        std::vector<PickleValue*> rest(items->begin() + 1, items->end());
        auto args = Container(Kind::kTuple, rest);
        if (!args.ok()) return args.status();
        PV_RETURN_IF_ERROR(push_new(Call(at, items->front(), *args)));
        break;
      }
      case 'R':  // REDUCE
      case 0x81: {  // NEWOBJ
        auto args = Pop(at, op == 'R' ? "REDUCE" : "NEWOBJ");
        if (!args.ok()) return args.status();
        auto callable = Pop(at, op == 'R' ? "REDUCE" : "NEWOBJ");
        if (!callable.ok()) return callable.status();
        if ((*args)->kind != Kind::kTuple) {
          return Fail(at, std::string(op == 'R' ? "REDUCE" : "NEWOBJ") + " whose arguments are a " +
                              std::string((*args)->KindName()) + " (expected a tuple)");
        }
        PV_RETURN_IF_ERROR(push_new(Call(at, *callable, *args)));
        break;
      }
      case 0x92: {  // NEWOBJ_EX: cls args kwargs
        auto kwargs = Pop(at, "NEWOBJ_EX");
        if (!kwargs.ok()) return kwargs.status();
        auto args = Pop(at, "NEWOBJ_EX");
        if (!args.ok()) return args.status();
        auto cls = Pop(at, "NEWOBJ_EX");
        if (!cls.ok()) return cls.status();
        if ((*args)->kind != Kind::kTuple) return Fail(at, "NEWOBJ_EX whose arguments are not a tuple");
        auto v = Call(at, *cls, *args);
        if (!v.ok()) return v.status();
        if ((*v)->kind == Kind::kObject) (*v)->state = *kwargs;
        PV_RETURN_IF_ERROR(Push(*v));
        break;
      }
      case 'b': {  // BUILD
        auto state = Pop(at, "BUILD");
        if (!state.ok()) return state.status();
        auto target = Top(at, "BUILD");
        if (!target.ok()) return target.status();
        (*target)->state = *state;
        break;
      }
      case 'P':  // PERSID (text)
      case 'Q': {  // BINPERSID
        PickleValue* pid = nullptr;
        if (op == 'P') {
          auto text = line(at);
          if (!text.ok()) return text.status();
          auto v = Text(Kind::kString, std::string(*text));
          if (!v.ok()) return v.status();
          pid = *v;
        } else {
          auto v = Pop(at, "BINPERSID");
          if (!v.ok()) return v.status();
          pid = *v;
        }
        if (!load_) return Fail(at, "a persistent id where none is expected");
        auto storage = load_(*pid);
        if (!storage.ok()) return storage.status();
        auto v = New(Kind::kStorage);
        if (!v.ok()) return v.status();
        (*v)->index = *storage;
        PV_RETURN_IF_ERROR(Push(*v));
        break;
      }
      case 'g':  // GET
      case 'p': {  // PUT
        auto text = line(at);
        if (!text.ok()) return text.status();
        auto key = internal::ParseInt(*text);
        if (!key || *key < 0) return Fail(at, "memo key " + Quote(*text) + " is not a number");
        PV_RETURN_IF_ERROR(op == 'g' ? memo_get(at, static_cast<std::uint64_t>(*key))
                                     : memo_put(at, static_cast<std::uint64_t>(*key)));
        break;
      }
      case 'h':  // BINGET
      case 'j':  // LONG_BINGET
      case 'q':  // BINPUT
      case 'r': {  // LONG_BINPUT
        auto key = uint_arg(at, (op == 'h' || op == 'q') ? 1 : 4);
        if (!key.ok()) return key.status();
        PV_RETURN_IF_ERROR((op == 'h' || op == 'j') ? memo_get(at, *key) : memo_put(at, *key));
        break;
      }
      case 0x94:  // MEMOIZE
        PV_RETURN_IF_ERROR(memo_put(at, memo_.size()));
        break;
      case 0x97:  // NEXT_BUFFER
      case 0x98:  // READONLY_BUFFER
        return util::FailedPrecondition(what_ + ": pickle byte " + std::to_string(at) +
                                        ": out-of-band buffers (pickle protocol 5) are not supported");
      default: {
        static constexpr char kHex[] = "0123456789abcdef";
        return Fail(at, std::string("unknown opcode 0x") + kHex[op >> 4] + kHex[op & 15]);
      }
    }
  }
}

// ---- checks after the pickle ------------------------------------------------------------------

// No cycles, nesting at most max_depth (an iterative walk: the input decides the depth).
util::Status CheckGraph(const PickleValue* root, const std::string& what, int max_depth) {
  enum Color : std::uint8_t { kGray = 1, kBlack = 2 };
  std::unordered_map<const PickleValue*, std::pair<Color, int>> seen;  // color, depth below
  struct Frame {
    const PickleValue* v;
    std::vector<const PickleValue*> children;
    std::size_t next = 0;
    int depth = 0;
  };
  auto children = [](const PickleValue* v) {
    std::vector<const PickleValue*> c(v->items.begin(), v->items.end());
    for (const auto& [k, val] : v->entries) {
      c.push_back(k);
      c.push_back(val);
    }
    if (v->state != nullptr) c.push_back(v->state);
    return c;
  };
  std::vector<Frame> stack;
  stack.push_back({root, children(root)});
  seen[root] = {kGray, 0};
  while (!stack.empty()) {
    Frame& f = stack.back();
    if (f.next == f.children.size()) {
      seen[f.v] = {kBlack, f.depth};
      const int d = f.depth + 1;
      stack.pop_back();
      if (!stack.empty()) stack.back().depth = std::max(stack.back().depth, d);
      continue;
    }
    const PickleValue* c = f.children[f.next++];
    auto it = seen.find(c);
    if (it != seen.end()) {
      if (it->second.first == kGray) return util::ParseError(what + ": the pickle's values form a cycle (a container inside itself)");
      f.depth = std::max(f.depth, it->second.second + 1);
      continue;
    }
    if (static_cast<int>(stack.size()) >= max_depth) {
      return util::InvalidArgument(what + ": values nested deeper than " + std::to_string(max_depth) +
                                   " levels (TorchReadLimits::max_depth)");
    }
    seen[c] = {kGray, 0};
    stack.push_back({c, children(c)});
  }
  return util::Status();
}

// Sizes and extents are computed in 128 bits, so no shape or stride of the file can overflow them.
__extension__ using Wide = __int128;

// Every tensor's elements lie inside its storage; sizes do not overflow.
util::Status CheckTensors(const TorchFile& file, const std::string& what) {
  for (std::size_t i = 0; i < file.tensors.size(); ++i) {
    const TorchTensor& t = file.tensors[i];
    const TorchStorage& s = file.storages[static_cast<std::size_t>(t.storage)];
    const std::string which = what + ": tensor " + std::to_string(i) + " (storage '" + s.key + "')";
    if (t.offset < 0) return util::ParseError(which + ": negative storage offset " + std::to_string(t.offset));
    Wide numel = 1, last = t.offset;
    for (std::size_t d = 0; d < t.shape.size(); ++d) {
      if (t.shape[d] < 0 || t.strides[d] < 0) {
        return util::ParseError(which + ": negative size or stride in " + t.ShapeText());
      }
      numel *= t.shape[d];
      if (numel > (Wide{1} << 62)) return util::ParseError(which + ": shape " + t.ShapeText() + " is too large");
      if (t.shape[d] > 0) last += static_cast<Wide>(t.shape[d] - 1) * t.strides[d];
      if (last > (Wide{1} << 62)) return util::ParseError(which + ": strides reach past any storage");
    }
    if (numel == 0) continue;
    const Wide need = (last + 1) * Info(t.dtype).size;
    if (need > static_cast<Wide>(s.nbytes)) {
      return util::ParseError(which + ": shape " + t.ShapeText() + " at offset " + std::to_string(t.offset) +
                              " needs " + std::to_string(static_cast<long long>(need)) + " bytes; the storage has " +
                              std::to_string(s.nbytes));
    }
    // A view may repeat elements (stride 0); what it would expand to is bounded by the file.
    const Wide dense = numel * Info(t.dtype).size;
    if (dense > static_cast<Wide>(4) * static_cast<Wide>(s.nbytes) + (Wide{64} << 20)) {
      return util::InvalidArgument(which + ": shape " + t.ShapeText() + " expands its " + std::to_string(s.nbytes) +
                                   "-byte storage more than 4 times");
    }
  }
  return util::Status();
}

// Big-endian storages → little-endian copies.
void SwapStorages(TorchFile& file) {
  for (TorchStorage& s : file.storages) {
    const int unit = Info(s.dtype).swap_unit;
    if (unit == 1) continue;
    auto copy = std::make_shared<std::vector<std::uint8_t>>(s.data(), s.data() + s.nbytes);
    for (std::size_t i = 0; i + static_cast<std::size_t>(unit) <= copy->size(); i += static_cast<std::size_t>(unit)) {
      std::reverse(copy->begin() + static_cast<std::ptrdiff_t>(i), copy->begin() + static_cast<std::ptrdiff_t>(i) + unit);
    }
    s.buffer = std::move(copy);
    s.begin = 0;
  }
}

// The persistent id ('storage', torch.<Type>Storage, key, location, numel[, view]) → its parts.
struct StorageId {
  TorchDType dtype;
  std::string key;
  std::string location;
  std::int64_t numel;
  const PickleValue* view = nullptr;  // legacy: (view_key, offset, size) or None
};

util::Result<StorageId> ParseStorageId(const PickleValue& pid, const std::string& what) {
  const auto bad = [&](const std::string& why) {
    return util::ParseError(what + ": persistent id " + why + " (expected ('storage', torch.<Type>Storage, key, location, numel))");
  };
  if (pid.kind != Kind::kTuple || pid.items.size() < 5) return bad("is not a 5-tuple");
  const auto& a = pid.items;
  if (!a[0]->is_string() || a[0]->text != "storage") return bad("does not start with 'storage'");
  if (a[1]->kind != Kind::kGlobal) return bad("names no storage type");
  std::string type = a[1]->text;
  for (std::string_view module : {"torch.cuda.", "torch."}) {
    if (type.starts_with(module)) {
      type.erase(0, module.size());
      break;
    }
  }
  StorageId id{};
  bool known = false;
  for (const DTypeInfo& d : kDTypes) {
    if (type == d.storage) {
      id.dtype = d.dtype;
      known = true;
    }
  }
  if (type == "UntypedStorage" || type == "storage.UntypedStorage" || type == "storage._UntypedStorage") {
    id.dtype = TorchDType::kUInt8;
    known = true;
  }
  if (!known) {
    return util::FailedPrecondition(what + ": storage type " + a[1]->text +
                                    " is not supported (float, double, half, bfloat16, int8-64, uint8, bool, complex)");
  }
  if (!a[2]->is_string()) return bad("has a key that is not a str");
  if (!a[3]->is_string()) return bad("has a location that is not a str");
  if (a[4]->kind != Kind::kInt || a[4]->integer < 0) return bad("has a numel that is not a non-negative int");
  id.key = a[2]->text;
  id.location = a[3]->text;
  id.numel = a[4]->integer;
  if (a.size() > 5 && a[5]->kind != Kind::kNone) id.view = a[5];
  return id;
}

// ---- zip (the archive itself: zip.h) -----------------------------------------------------------

using internal::ZipMember;
constexpr std::string_view kInflateLimit = "TorchReadLimits::max_inflated_bytes";

util::Status ParseZip(TorchFile& file, std::shared_ptr<const std::vector<std::uint8_t>> bytes,
                      const TorchReadLimits& limits) {
  const std::string& what = file.path;
  auto members = internal::ReadZipDirectory(*bytes, what);
  if (!members.ok()) return members.status();
  // data.pkl at the top of one folder (torch.save: "<name>/data.pkl").
  const ZipMember* pkl = nullptr;
  std::string root;
  for (const ZipMember& m : *members) {
    if (m.name == "data.pkl" || (m.name.ends_with("/data.pkl") && std::count(m.name.begin(), m.name.end(), '/') == 1)) {
      if (pkl == nullptr || m.name.size() < pkl->name.size()) {
        pkl = &m;
        root = m.name.substr(0, m.name.size() - std::string_view("data.pkl").size());
      }
    }
  }
  if (pkl == nullptr) {
    return util::ParseError(what + ": a zip archive without data.pkl: not a file torch.save wrote");
  }
  std::map<std::string, const ZipMember*> by_name;
  for (const ZipMember& m : *members) by_name.emplace(m.name, &m);
  std::uint64_t inflate_budget = limits.max_inflated_bytes;
  if (auto it = by_name.find(root + "byteorder"); it != by_name.end()) {
    auto order = internal::ReadZipMember(bytes, *it->second, what, inflate_budget, kInflateLimit);
    if (!order.ok()) return order.status();
    const std::string text(reinterpret_cast<const char*>(order->buffer->data() + order->begin), order->size);
    if (text != "little" && text != "big") {
      return util::ParseError(what + ": byteorder record " + Quote(text) + " (expected 'little' or 'big')");
    }
    file.big_endian = text == "big";
  }
  auto pickle = internal::ReadZipMember(bytes, *pkl, what, inflate_budget, kInflateLimit);
  if (!pickle.ok()) return pickle.status();

  std::map<std::string, int> storage_index;
  PersistentLoad load = [&](const PickleValue& pid) -> util::Result<int> {
    auto id = ParseStorageId(pid, what);
    if (!id.ok()) return id.status();
    if (auto it = storage_index.find(id->key); it != storage_index.end()) {
      if (file.storages[static_cast<std::size_t>(it->second)].dtype != id->dtype) {
        return util::ParseError(what + ": storage '" + id->key + "' is named with two element types");
      }
      return it->second;
    }
    const std::string member = root + "data/" + id->key;
    auto m = by_name.find(member);
    if (m == by_name.end()) return util::ParseError(what + ": storage '" + id->key + "' has no member " + member);
    auto data = internal::ReadZipMember(bytes, *m->second, what, inflate_budget, kInflateLimit);
    if (!data.ok()) return data.status();
    const int size = Info(id->dtype).size;
    if (static_cast<std::uint64_t>(id->numel) > data->size / static_cast<std::uint64_t>(size)) {
      return util::ParseError(what + ": storage '" + id->key + "' records " + std::to_string(id->numel) + " " +
                              std::string(TorchDTypeName(id->dtype)) + " elements; its member has " +
                              std::to_string(data->size) + " bytes");
    }
    TorchStorage s;
    s.key = id->key;
    s.dtype = id->dtype;
    s.location = id->location;
    s.numel = id->numel;
    s.buffer = data->buffer;
    s.begin = data->begin;
    s.nbytes = static_cast<std::size_t>(id->numel) * static_cast<std::size_t>(size);
    file.storages.push_back(std::move(s));
    storage_index.emplace(id->key, static_cast<int>(file.storages.size() - 1));
    return static_cast<int>(file.storages.size() - 1);
  };
  PickleMachine machine(file, what, limits, load);
  std::size_t pos = 0;
  std::span<const std::uint8_t> pkl_bytes(pickle->buffer->data() + pickle->begin, pickle->size);
  auto root_value = machine.Run(pkl_bytes, pos);
  if (!root_value.ok()) return root_value.status();
  file.root = *root_value;
  file.protocol = machine.protocol();
  file.format = "zip";
  return util::Status();
}

// ---- legacy ---------------------------------------------------------------------------------

util::Status ParseLegacy(TorchFile& file, std::shared_ptr<const std::vector<std::uint8_t>> bytes,
                         const TorchReadLimits& limits) {
  const std::string& what = file.path;
  const std::vector<std::uint8_t>& b = *bytes;
  if (b.size() > 262 && std::memcmp(&b[257], "ustar", 5) == 0) {
    return util::FailedPrecondition(what + ": a tar archive (the format of PyTorch before 0.4) is not supported");
  }
  const auto not_torch = [&](const std::string& why) {
    return util::ParseError(what + ": not a file torch.save wrote (" + why +
                            "; expected a zip archive, or the legacy format that starts with its magic number)");
  };
  if (b.empty() || b[0] != 0x80) return not_torch("no pickle at the start");
  std::size_t pos = 0;
  PickleMachine plain(file, what, limits, nullptr);
  auto magic = plain.Run(b, pos);
  if (!magic.ok() || (*magic)->kind != Kind::kBigInt || (*magic)->text != "0x1950a86a20f9469cfc6c") {
    return not_torch("the first pickle is not the legacy magic number");
  }
  auto version = plain.Run(b, pos);
  if (!version.ok()) return version.status();
  if ((*version)->kind != Kind::kInt || (*version)->integer != 1001) {
    return util::FailedPrecondition(what + ": legacy protocol version " + (*version)->Describe(file) + " (expected 1001)");
  }
  auto sys_info = plain.Run(b, pos);
  if (!sys_info.ok()) return sys_info.status();
  if ((*sys_info)->is_dict()) {
    if (const PickleValue* little = (*sys_info)->Find("little_endian"); little && little->kind == Kind::kBool) {
      file.big_endian = !little->boolean;
    }
  }
  std::map<std::string, int> storage_index;
  // Legacy views (PyTorch < 1.0): (view_key, offset, size) of a root storage.
  struct View {
    std::string root;
    std::int64_t offset;
  };
  std::map<int, View> views;
  PersistentLoad load = [&](const PickleValue& pid) -> util::Result<int> {
    auto id = ParseStorageId(pid, what);
    if (!id.ok()) return id.status();
    std::string key = id->key;
    std::int64_t view_offset = 0;
    std::int64_t numel = id->numel;
    if (id->view != nullptr) {
      const PickleValue* v = id->view;
      if (v->kind != Kind::kTuple || v->items.size() != 3 || !v->items[0]->is_string() ||
          v->items[1]->kind != Kind::kInt || v->items[2]->kind != Kind::kInt || v->items[1]->integer < 0 ||
          v->items[2]->integer < 0) {
        return util::ParseError(what + ": storage view record is not (key, offset, size)");
      }
      key = v->items[0]->text;
      view_offset = v->items[1]->integer;
      numel = v->items[2]->integer;
    }
    if (auto it = storage_index.find(key); it != storage_index.end()) return it->second;
    TorchStorage s;
    s.key = key;
    s.dtype = id->dtype;
    s.location = id->location;
    s.numel = numel;
    file.storages.push_back(std::move(s));
    const int index = static_cast<int>(file.storages.size() - 1);
    storage_index.emplace(key, index);
    if (id->view != nullptr) views[index] = {id->key, view_offset};
    return index;
  };
  PickleMachine machine(file, what, limits, load);
  auto root_value = machine.Run(b, pos);
  if (!root_value.ok()) return root_value.status();
  auto keys = plain.Run(b, pos);
  if (!keys.ok()) return keys.status();
  if ((*keys)->kind != Kind::kList) return util::ParseError(what + ": the storage key list is a " + std::string((*keys)->KindName()));
  // Element sizes of the root storages (views share their root's type).
  std::map<std::string, std::pair<TorchDType, std::size_t>> root_data;  // key → (dtype, byte offset in file)
  std::map<std::string, std::int64_t> root_numel;
  for (const PickleValue* k : (*keys)->items) {
    if (!k->is_string()) return util::ParseError(what + ": a storage key that is not a str");
    auto it = storage_index.find(k->text);
    TorchDType dtype;
    if (it != storage_index.end()) {
      dtype = file.storages[static_cast<std::size_t>(it->second)].dtype;
    } else {
      bool found = false;
      for (const auto& [index, view] : views) {
        if (view.root == k->text) {
          dtype = file.storages[static_cast<std::size_t>(index)].dtype;
          found = true;
          break;
        }
      }
      if (!found) return util::ParseError(what + ": storage '" + k->text + "' is listed but no tensor uses it");
    }
    if (b.size() - pos < 8) return util::ParseError(what + ": truncated before the data of storage '" + k->text + "'");
    std::uint64_t n = LoadLe(&b[pos], 8);
    if (file.big_endian) n = __builtin_bswap64(n);
    pos += 8;
    const std::uint64_t size = static_cast<std::uint64_t>(Info(dtype).size);
    if (n > (b.size() - pos) / size) {
      return util::ParseError(what + ": truncated: storage '" + k->text + "' says " + std::to_string(n) +
                              " elements, the file has room for " + std::to_string((b.size() - pos) / size));
    }
    root_data[k->text] = {dtype, pos};
    root_numel[k->text] = static_cast<std::int64_t>(n);
    pos += static_cast<std::size_t>(n * size);
  }
  for (std::size_t i = 0; i < file.storages.size(); ++i) {
    TorchStorage& s = file.storages[i];
    std::string root_key = s.key;
    std::int64_t offset = 0;
    if (auto v = views.find(static_cast<int>(i)); v != views.end()) {
      root_key = v->second.root;
      offset = v->second.offset;
    }
    auto r = root_data.find(root_key);
    if (r == root_data.end()) return util::ParseError(what + ": storage '" + root_key + "' is used but has no data");
    if (r->second.first != s.dtype) return util::ParseError(what + ": storage '" + root_key + "' is named with two element types");
    const std::int64_t have = root_numel[root_key];
    if (offset > have || s.numel > have - offset) {
      return util::ParseError(what + ": storage '" + s.key + "' records " + std::to_string(s.numel) +
                              " elements at offset " + std::to_string(offset) + "; its data has " + std::to_string(have));
    }
    s.buffer = bytes;
    s.begin = r->second.second + static_cast<std::size_t>(offset) * static_cast<std::size_t>(Info(s.dtype).size);
    s.nbytes = static_cast<std::size_t>(s.numel) * static_cast<std::size_t>(Info(s.dtype).size);
  }
  file.root = *root_value;
  file.protocol = machine.protocol();
  file.format = "legacy";
  return util::Status();
}

}  // namespace tfile
}  // namespace

std::string_view TorchDTypeName(TorchDType dtype) { return tfile::Info(dtype).name; }
int TorchDTypeSize(TorchDType dtype) { return tfile::Info(dtype).size; }

std::int64_t TorchTensor::numel() const {
  std::int64_t n = 1;
  for (std::int64_t d : shape) n *= d;
  return n;
}

std::string TorchTensor::ShapeText() const {
  std::vector<std::string> dims;
  for (std::int64_t d : shape) dims.push_back(std::to_string(d));
  return "[" + util::Join(dims, ", ") + "]";
}

const PickleValue* PickleValue::Find(std::string_view key) const {
  if (kind != Kind::kDict) return nullptr;
  for (auto it = entries.rbegin(); it != entries.rend(); ++it) {
    if (it->first->kind == Kind::kString && it->first->text == key) return it->second;
  }
  return nullptr;
}

std::string_view PickleValue::KindName() const {
  switch (kind) {
    case Kind::kNone: return "None";
    case Kind::kBool: return "bool";
    case Kind::kInt:
    case Kind::kBigInt: return "int";
    case Kind::kFloat: return "float";
    case Kind::kString: return "str";
    case Kind::kBytes: return "bytes";
    case Kind::kList: return "list";
    case Kind::kTuple: return "tuple";
    case Kind::kDict: return "dict";
    case Kind::kSet: return "set";
    case Kind::kGlobal: return "global";
    case Kind::kObject: return "object";
    case Kind::kTensor: return "tensor";
    case Kind::kStorage: return "storage";
  }
  return "?";
}

std::string PickleValue::Describe(const TorchFile& file) const {
  switch (kind) {
    case Kind::kNone: return "None";
    case Kind::kBool: return boolean ? "bool True" : "bool False";
    case Kind::kInt: return "int " + std::to_string(integer);
    case Kind::kBigInt: return "int " + text;
    case Kind::kFloat: {
      std::string text = internal::FormatDouble(real);  // as Python's repr: 1.0, not 1
      if (text.find_first_of(".en") == std::string::npos) text += ".0";
      return "float " + text;
    }
    case Kind::kString: return "str " + tfile::Quote(text);
    case Kind::kBytes: return "bytes (" + std::to_string(text.size()) + ")";
    case Kind::kList:
    case Kind::kTuple:
    case Kind::kSet: return std::string(KindName()) + " of " + std::to_string(items.size());
    case Kind::kDict: return "dict (" + std::to_string(entries.size()) + " entries)";
    case Kind::kGlobal: return "global " + text;
    case Kind::kObject: return "object " + text;
    case Kind::kTensor: {
      const TorchTensor& t = file.tensors[static_cast<std::size_t>(index)];
      return std::string(t.parameter ? "parameter " : "tensor ") + std::string(TorchDTypeName(t.dtype)) + " " +
             t.ShapeText();
    }
    case Kind::kStorage: {
      const TorchStorage& s = file.storages[static_cast<std::size_t>(index)];
      return "storage " + std::string(TorchDTypeName(s.dtype)) + " (" + std::to_string(s.numel) + ")";
    }
  }
  return "?";
}

util::Result<std::unique_ptr<TorchFile>> ParseTorchFile(std::vector<std::uint8_t> bytes, const std::string& name,
                                                        const TorchReadLimits& limits) {
  auto file = std::make_unique<TorchFile>();
  file->path = name;
  auto shared = std::make_shared<const std::vector<std::uint8_t>>(std::move(bytes));
  if (shared->size() > limits.max_file_bytes) {
    return util::InvalidArgument(name + ": " + std::to_string(shared->size()) +
                                 " bytes, over TorchReadLimits::max_file_bytes");
  }
  const bool zip = internal::StartsLikeZip(*shared);
  util::Status s = zip ? tfile::ParseZip(*file, shared, limits) : tfile::ParseLegacy(*file, shared, limits);
  if (!s.ok()) return s;
  PV_RETURN_IF_ERROR(tfile::CheckGraph(file->root, name, limits.max_depth));
  if (file->big_endian) tfile::SwapStorages(*file);
  PV_RETURN_IF_ERROR(tfile::CheckTensors(*file, name));
  return file;
}

util::Result<std::unique_ptr<TorchFile>> ReadTorchFile(const std::string& path, const TorchReadLimits& limits) {
  auto bytes = internal::ReadFileBytesUpTo(path, limits.max_file_bytes, "TorchReadLimits::max_file_bytes");
  if (!bytes.ok()) return bytes.status();
  return ParseTorchFile(std::move(bytes).value(), path, limits);
}

util::Result<StateDictView> FindStateDict(const TorchFile& file) {
  const auto tensors_of = [&](const PickleValue* dict, StateDictView& view) {
    for (const auto& [k, v] : dict->entries) {
      const std::string key = k->is_string() ? k->text : k->Describe(file);
      if (k->is_string() && v->kind == PickleValue::Kind::kTensor) {
        view.tensors.emplace_back(key, &file.tensors[static_cast<std::size_t>(v->index)]);
      } else {
        view.not_tensors.push_back(key + ": " + v->Describe(file));
      }
    }
  };
  StateDictView view;
  const PickleValue* root = file.root;
  if (root != nullptr && root->is_dict()) {
    for (const char* key : {"model_state", "state_dict", "model_state_dict", "model"}) {
      const PickleValue* inner = root->Find(key);
      if (inner == nullptr || !inner->is_dict()) continue;
      StateDictView candidate;
      tensors_of(inner, candidate);
      if (candidate.tensors.empty()) continue;
      candidate.where = key;
      for (const auto& [k, v] : root->entries) {
        if (k->is_string() && k->text == key) continue;
        candidate.others.push_back((k->is_string() ? k->text : k->Describe(file)) + ": " + v->Describe(file));
      }
      return candidate;
    }
    tensors_of(root, view);
    if (!view.tensors.empty()) return view;
  }
  return util::ParseError(file.path + ": no state_dict found: the top level is " +
                          (root ? root->Describe(file) : std::string("empty")) +
                          " (expected a dict of tensors, or a checkpoint holding one under 'model_state', "
                          "'state_dict', 'model_state_dict' or 'model')");
}

}  // namespace posevote::io
