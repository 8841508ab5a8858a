// The .npy / .npz readers (npy.h). The archive is read by zip.h, as torch.save's zip format is.
#include "posevote/io/npy.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>

#include "text_file.h"
#include "zip.h"

namespace posevote::io {

namespace {
// Named, so that the unity build's other io files never meet these helpers' names.
namespace npy {

struct DTypeInfo {
  NpyDType dtype;
  std::string_view name;
  std::string_view descr;      // as numpy writes it on a little-endian machine
  std::string_view alt_descr;  // also read ('<u1' for '|u1'); empty when none
  int size;
};
constexpr DTypeInfo kDTypes[] = {
    {NpyDType::kFloat32, "float32", "<f4", "", 4}, {NpyDType::kFloat64, "float64", "<f8", "", 8},
    {NpyDType::kInt32, "int32", "<i4", "", 4},     {NpyDType::kInt64, "int64", "<i8", "", 8},
    {NpyDType::kUInt8, "uint8", "|u1", "<u1", 1},  {NpyDType::kBool, "bool", "|b1", "<b1", 1},
};

const DTypeInfo& Info(NpyDType dtype) {
  for (const DTypeInfo& d : kDTypes) {
    if (d.dtype == dtype) return d;
  }
  PV_CHECK_MSG(false, "unknown NpyDType");
  return kDTypes[0];
}

// The header's dict literal: string keys; values a string, True/False, or a tuple of integers.
struct HeaderValue {
  enum class Kind { kString, kBool, kTuple, kOther } kind = Kind::kOther;
  std::string text;               // kString; kOther: the value's first characters
  bool boolean = false;
  std::vector<std::int64_t> ints;  // kTuple
};

class HeaderParser {
 public:
  HeaderParser(std::string_view text, const std::string& what) : s_(text), what_(what) {}

  // Every entry of the dict, in order.
  util::Result<std::vector<std::pair<std::string, HeaderValue>>> Parse() {
    std::vector<std::pair<std::string, HeaderValue>> entries;
    SkipSpace();
    if (!Eat('{')) return Fail("expected '{'");
    for (;;) {
      SkipSpace();
      if (Eat('}')) break;
      auto key = String();
      if (!key) return Fail("expected a quoted key or '}'");
      SkipSpace();
      if (!Eat(':')) return Fail("expected ':' after '" + *key + "'");
      SkipSpace();
      auto value = Value();
      if (!value.ok()) return value.status();
      entries.emplace_back(std::move(*key), std::move(value).value());
      SkipSpace();
      if (Eat('}')) break;
      if (!Eat(',')) return Fail("expected ',' or '}' after the value of '" + entries.back().first + "'");
    }
    SkipSpace();
    if (pos_ != s_.size()) return Fail("text after the closing '}'");
    return entries;
  }

 private:
  util::Status Fail(const std::string& why) const {
    return util::ParseError(what_ + ": malformed .npy header at character " + std::to_string(pos_) + ": " + why +
                            " (header: " + std::string(s_.substr(0, 120)) + ")");
  }
  void SkipSpace() {
    while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r')) ++pos_;
  }
  bool Eat(char c) {
    if (pos_ < s_.size() && s_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  std::optional<std::string> String() {
    if (pos_ >= s_.size() || (s_[pos_] != '\'' && s_[pos_] != '"')) return std::nullopt;
    const char quote = s_[pos_];
    const std::size_t end = s_.find(quote, pos_ + 1);
    if (end == std::string_view::npos) return std::nullopt;
    std::string out(s_.substr(pos_ + 1, end - pos_ - 1));
    pos_ = end + 1;
    return out;
  }
  util::Result<HeaderValue> Value() {
    HeaderValue v;
    if (auto text = String()) {
      v.kind = HeaderValue::Kind::kString;
      v.text = std::move(*text);
      return v;
    }
    for (const auto& [word, value] : {std::pair{std::string_view("True"), true}, std::pair{std::string_view("False"), false}}) {
      if (s_.substr(pos_, word.size()) == word) {
        pos_ += word.size();
        v.kind = HeaderValue::Kind::kBool;
        v.boolean = value;
        return v;
      }
    }
    if (Eat('(')) {
      v.kind = HeaderValue::Kind::kTuple;
      for (;;) {
        SkipSpace();
        if (Eat(')')) return v;
        const std::size_t start = pos_;
        while (pos_ < s_.size() && s_[pos_] >= '0' && s_[pos_] <= '9') ++pos_;
        if (pos_ == start || pos_ - start > 18) return Fail("expected a non-negative dimension (at most 18 digits)");
        v.ints.push_back(std::stoll(std::string(s_.substr(start, pos_ - start))));
        SkipSpace();
        if (Eat(')')) return v;
        if (!Eat(',')) return Fail("expected ',' or ')' in the shape");
      }
    }
    // A list (a structured dtype's descr) or anything else: recorded up to the next entry.
    const std::size_t start = pos_;
    int depth = 0;
    while (pos_ < s_.size()) {
      const char c = s_[pos_];
      if (c == '[' || c == '(' || c == '{') ++depth;
      if (c == ']' || c == ')' || c == '}') {
        if (depth == 0) break;
        --depth;
      }
      if (c == ',' && depth == 0) break;
      ++pos_;
    }
    if (pos_ == start) return Fail("expected a value");
    v.text = std::string(s_.substr(start, std::min<std::size_t>(pos_ - start, 60)));
    return v;
  }

  std::string_view s_;
  const std::string& what_;
  std::size_t pos_ = 0;
};

util::Result<NpyDType> ParseDescr(const HeaderValue& descr, const std::string& what) {
  std::string supported;
  for (const DTypeInfo& d : kDTypes) supported += (supported.empty() ? "" : ", ") + std::string(d.descr);
  if (descr.kind != HeaderValue::Kind::kString) {
    return util::FailedPrecondition(what + ": element type " + descr.text +
                                    " is a structured dtype, which this reader does not read (supported: " + supported + ")");
  }
  for (const DTypeInfo& d : kDTypes) {
    if (descr.text == d.descr || (!d.alt_descr.empty() && descr.text == d.alt_descr)) return d.dtype;
  }
  const std::string why = !descr.text.empty() && descr.text[0] == '>' ? "big-endian element type '" : "element type '";
  return util::FailedPrecondition(what + ": " + why + descr.text + "' is not read (supported: " + supported + ")");
}

// The Fortran-order elements `data` in C order.
std::vector<std::uint8_t> FortranToC(const std::vector<std::uint8_t>& data, const std::vector<std::int64_t>& shape,
                                     int size) {
  const std::size_t rank = shape.size();
  std::int64_t numel = 1;
  for (std::int64_t d : shape) numel *= d;
  std::vector<std::uint8_t> out(data.size());
  if (numel == 0) return out;
  // Fortran strides (in elements) of each axis; walk the C-order multi-index.
  std::vector<std::int64_t> f_stride(rank, 1);
  for (std::size_t a = 1; a < rank; ++a) f_stride[a] = f_stride[a - 1] * shape[a - 1];
  std::vector<std::int64_t> index(rank, 0);
  std::int64_t f = 0;
  for (std::int64_t c = 0; c < numel; ++c) {
    std::memcpy(&out[static_cast<std::size_t>(c) * size], &data[static_cast<std::size_t>(f) * size], size);
    for (std::size_t a = rank; a-- > 0;) {
      if (++index[a] < shape[a]) {
        f += f_stride[a];
        break;
      }
      f -= f_stride[a] * (shape[a] - 1);
      index[a] = 0;
    }
  }
  return out;
}

}  // namespace npy
}  // namespace

std::string_view NpyDTypeName(NpyDType dtype) { return npy::Info(dtype).name; }
int NpyDTypeSize(NpyDType dtype) { return npy::Info(dtype).size; }

std::int64_t NpyArray::numel() const {
  std::int64_t n = 1;
  for (std::int64_t d : shape) n *= d;
  return n;
}

std::string NpyArray::ShapeText() const {
  std::string out = "(";
  for (std::size_t a = 0; a < shape.size(); ++a) out += (a ? ", " : "") + std::to_string(shape[a]);
  return out + (shape.size() == 1 ? ",)" : ")");
}

double NpyArray::Real(std::int64_t i) const {
  const std::uint8_t* p = data.data() + static_cast<std::size_t>(i) * NpyDTypeSize(dtype);
  switch (dtype) {
    case NpyDType::kFloat32: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case NpyDType::kFloat64: {
      double v;
      std::memcpy(&v, p, 8);
      return v;
    }
    default: return static_cast<double>(Integer(i));
  }
}

std::int64_t NpyArray::Integer(std::int64_t i) const {
  const std::uint8_t* p = data.data() + static_cast<std::size_t>(i) * NpyDTypeSize(dtype);
  switch (dtype) {
    case NpyDType::kInt32: return static_cast<std::int32_t>(internal::LoadLe(p, 4));
    case NpyDType::kInt64: return static_cast<std::int64_t>(internal::LoadLe(p, 8));
    case NpyDType::kUInt8: return p[0];
    case NpyDType::kBool: return p[0] != 0 ? 1 : 0;
    default: return static_cast<std::int64_t>(Real(i));
  }
}

util::Result<NpyArray> ParseNpy(const std::uint8_t* data, std::size_t size, const std::string& what) {
  static constexpr std::uint8_t kMagic[] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
  if (size < 10 || std::memcmp(data, kMagic, sizeof(kMagic)) != 0) {
    return util::ParseError(what + ": not an .npy array (expected the magic \\x93NUMPY and a header; " +
                            std::to_string(size) + " bytes)");
  }
  const int major = data[6];
  if (major < 1 || major > 3) {
    return util::FailedPrecondition(what + ": .npy format version " + std::to_string(major) + "." +
                                    std::to_string(data[7]) + " (versions 1.0, 2.0 and 3.0 are read)");
  }
  const std::size_t prefix = major == 1 ? 10 : 12;
  if (size < prefix) return util::ParseError(what + ": truncated .npy header");
  const std::uint64_t header_len = internal::LoadLe(data + 8, major == 1 ? 2 : 4);
  if (header_len > size - prefix) {
    return util::ParseError(what + ": the .npy header claims " + std::to_string(header_len) + " bytes, the file has " +
                            std::to_string(size - prefix) + " after the prefix (truncated?)");
  }
  const std::string_view header(reinterpret_cast<const char*>(data + prefix), static_cast<std::size_t>(header_len));
  auto entries = npy::HeaderParser(header, what).Parse();
  if (!entries.ok()) return entries.status();
  const npy::HeaderValue* descr = nullptr;
  const npy::HeaderValue* fortran = nullptr;
  const npy::HeaderValue* shape = nullptr;
  for (const auto& [key, value] : *entries) {
    const npy::HeaderValue** slot = key == "descr" ? &descr : key == "fortran_order" ? &fortran : key == "shape" ? &shape : nullptr;
    if (slot == nullptr) {
      return util::ParseError(what + ": .npy header key '" + key + "' (expected only 'descr', 'fortran_order', 'shape')");
    }
    if (*slot != nullptr) return util::ParseError(what + ": .npy header key '" + key + "' appears twice");
    *slot = &value;
  }
  for (const auto& [name, value] : {std::pair{"descr", descr}, std::pair{"fortran_order", fortran}, std::pair{"shape", shape}}) {
    if (value == nullptr) return util::ParseError(what + ": the .npy header has no '" + std::string(name) + "'");
  }
  if (fortran->kind != npy::HeaderValue::Kind::kBool) {
    return util::ParseError(what + ": .npy header 'fortran_order' is not True or False");
  }
  if (shape->kind != npy::HeaderValue::Kind::kTuple) {
    return util::ParseError(what + ": .npy header 'shape' is not a tuple of integers");
  }
  auto dtype = npy::ParseDescr(*descr, what);
  if (!dtype.ok()) return dtype.status();

  NpyArray array;
  array.dtype = *dtype;
  array.shape = shape->ints;
  const std::size_t available = size - prefix - static_cast<std::size_t>(header_len);
  const std::uint64_t element = static_cast<std::uint64_t>(NpyDTypeSize(array.dtype));
  // numel × element, refusing an overflow: any count above what the data can hold is an error.
  std::uint64_t needed = element;
  bool fits = true;
  for (std::int64_t d : array.shape) {
    const std::uint64_t ud = static_cast<std::uint64_t>(d);
    if (ud != 0 && needed > std::numeric_limits<std::uint64_t>::max() / ud) fits = false;
    needed = fits ? needed * ud : needed;
  }
  if (!fits || needed != available) {
    return util::ParseError(what + ": shape " + array.ShapeText() + " of " + std::string(NpyDTypeName(array.dtype)) +
                            " needs " + (fits ? std::to_string(needed) : std::string("more than 2^64")) +
                            " bytes of data; the array has " + std::to_string(available) +
                            (fits && needed > available ? " (truncated?)" : ""));
  }
  array.data.assign(data + (size - available), data + size);
  if (fortran->boolean && array.shape.size() > 1) array.data = npy::FortranToC(array.data, array.shape, NpyDTypeSize(array.dtype));
  return array;
}

util::Result<NpyArray> ReadNpy(const std::filesystem::path& path, const NpyReadLimits& limits) {
  auto bytes = internal::ReadFileBytesUpTo(path, limits.max_file_bytes, "NpyReadLimits::max_file_bytes");
  if (!bytes.ok()) return bytes.status();
  return ParseNpy(bytes->data(), bytes->size(), path.string());
}

const NpyArray* NpzFile::Find(std::string_view name) const {
  for (const auto& [n, array] : arrays) {
    if (n == name) return &array;
  }
  return nullptr;
}

std::string NpzFile::Names() const {
  std::string out;
  for (const auto& [n, array] : arrays) out += (out.empty() ? "" : ", ") + n;
  return out.empty() ? "none" : out;
}

util::Result<NpzFile> ParseNpz(std::vector<std::uint8_t> bytes, const std::string& name, const NpyReadLimits& limits) {
  if (bytes.size() > limits.max_file_bytes) {
    return util::InvalidArgument(name + ": " + std::to_string(bytes.size()) + " bytes, over NpyReadLimits::max_file_bytes");
  }
  if (!internal::StartsLikeZip(bytes) && !(bytes.size() >= 4 && internal::LoadLe(bytes.data(), 4) == 0x06054b50)) {
    return util::ParseError(name + ": not an .npz file (expected a zip archive, as numpy.savez writes)");
  }
  auto archive = std::make_shared<const std::vector<std::uint8_t>>(std::move(bytes));
  auto members = internal::ReadZipDirectory(*archive, name);
  if (!members.ok()) return members.status();
  NpzFile file;
  file.path = name;
  std::uint64_t budget = limits.max_inflated_bytes;
  for (const internal::ZipMember& m : *members) {
    if (!m.name.ends_with(".npy")) continue;
    const std::string array_name = m.name.substr(0, m.name.size() - 4);
    if (file.Find(array_name) != nullptr) return util::ParseError(name + ": member '" + m.name + "' appears twice");
    auto member = internal::ReadZipMember(archive, m, name, budget, "NpyReadLimits::max_inflated_bytes");
    if (!member.ok()) return member.status();
    auto array = ParseNpy(member->data(), member->size, name + ": member '" + m.name + "'");
    if (!array.ok()) return array.status();
    file.arrays.emplace_back(array_name, std::move(array).value());
  }
  return file;
}

util::Result<NpzFile> ReadNpz(const std::filesystem::path& path, const NpyReadLimits& limits) {
  auto bytes = internal::ReadFileBytesUpTo(path, limits.max_file_bytes, "NpyReadLimits::max_file_bytes");
  if (!bytes.ok()) return bytes.status();
  return ParseNpz(std::move(bytes).value(), path.string(), limits);
}

}  // namespace posevote::io
