// A reader of the files PyTorch's torch.save writes, without LibTorch and without executing
// anything (docs/network.md, "Checkpoint files"):
//   - the zip format (PyTorch >= 1.6): `<root>/data.pkl` (the pickled object), `<root>/data/<key>`
//     (one member per storage), optional `<root>/byteorder` ("little" | "big"); members stored or
//     deflated, zip64 records accepted;
//   - the legacy format (PyTorch < 1.6, `_use_new_zipfile_serialization=False`): five pickles in a
//     row (magic number, protocol version 1001, sys_info, the object, the sorted storage keys), then
//     per key an int64 element count and the raw elements.
// The pickle is run by a pickle machine that knows every opcode of protocols 0-5 (out-of-band
// buffers excepted) and builds values only: None, bool, int (any size), float, str, bytes, list,
// tuple, dict (insertion order kept; `collections.OrderedDict` is a dict), set, global references,
// and opaque objects for whatever else a pickle reconstructs (an optimizer class, an argparse
// Namespace, numpy scalars: callable, arguments and state recorded, nothing imported or run).
// Tensors come from `torch._utils._rebuild_tensor_v2` / `_rebuild_tensor` / `_rebuild_parameter`
// (and `torch._tensor._rebuild_from_type_v2` around them) on storages named by persistent ids
// ('storage', torch.<Type>Storage, key, location, numel[, view]).
//
// It is a parser of untrusted bytes: every size, offset, stride and memo reference is checked;
// cycles, nesting deeper than `max_depth`, and budgets exceeded are errors. Errors name the file
// and say what was expected: kNotFound / kIoError (reading), kParseError (not a torch file,
// truncated, damaged, malformed pickle or tensor record), kFailedPrecondition (a valid file using
// something this reader does not support: out-of-band buffers, quantized storages),
// kInvalidArgument (a limit of TorchReadLimits exceeded; the message names the limit).
//
// Thread-safety: a TorchFile is immutable after reading; reading is reentrant.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "posevote/util/status.h"

namespace posevote::io {

enum class TorchDType {
  kFloat32, kFloat64, kFloat16, kBFloat16, kInt8, kInt16, kInt32, kInt64, kUInt8, kBool,
  kComplex64, kComplex128,
};
std::string_view TorchDTypeName(TorchDType dtype);  // "float32", …, as torch prints them
int TorchDTypeSize(TorchDType dtype);               // bytes per element

// One storage of the file: its elements, little-endian (a big-endian file is swapped on reading).
struct TorchStorage {
  std::string key;       // "0", "1", … (zip) or the writer's id (legacy)
  TorchDType dtype = TorchDType::kFloat32;
  std::string location;  // "cpu", "cuda:0", … as recorded (the bytes are read either way)
  std::int64_t numel = 0;
  std::shared_ptr<const std::vector<std::uint8_t>> buffer;  // shared with other storages
  std::size_t begin = 0;                                      // first byte in *buffer
  std::size_t nbytes = 0;
  const std::uint8_t* data() const { return buffer->data() + begin; }
};

// A tensor record: a strided view of one storage (offset, shape and strides in elements), every
// element inside the storage (checked on reading).
struct TorchTensor {
  int storage = -1;  // index in TorchFile::storages
  TorchDType dtype = TorchDType::kFloat32;
  std::int64_t offset = 0;
  std::vector<std::int64_t> shape;
  std::vector<std::int64_t> strides;
  bool requires_grad = false;
  bool parameter = false;  // rebuilt through _rebuild_parameter (an nn.Parameter)
  std::int64_t numel() const;
  // "[64, 3, 7, 7]" ("[]" for a scalar).
  std::string ShapeText() const;
};

// A value of the pickle. Nodes live in their TorchFile and point at each other (shared subtrees
// are shared, as the pickle's memo made them; there are no cycles).
struct PickleValue {
  enum class Kind { kNone, kBool, kInt, kBigInt, kFloat, kString, kBytes, kList, kTuple, kDict, kSet,
                    kGlobal, kObject, kTensor, kStorage };
  Kind kind = Kind::kNone;
  bool boolean = false;
  std::int64_t integer = 0;
  double real = 0;
  // kString: UTF-8 text; kBytes: the bytes; kBigInt: decimal text; kGlobal: "module.name";
  // kObject: the callable's or class's "module.name".
  std::string text;
  // kList, kTuple, kSet: the elements; kObject: the tuple of arguments it was made with, then
  // anything appended to it.
  std::vector<const PickleValue*> items;
  // kDict: the entries in order; kObject: entries set on it (SETITEM).
  std::vector<std::pair<const PickleValue*, const PickleValue*>> entries;
  const PickleValue* state = nullptr;  // BUILD's argument (attributes), if any
  int index = -1;                      // kTensor: TorchFile::tensors index; kStorage: storages index

  bool is_string() const { return kind == Kind::kString; }
  bool is_dict() const { return kind == Kind::kDict; }
  // The value of the entry whose key is the string `key` (kDict only), or nullptr.
  const PickleValue* Find(std::string_view key) const;
  // "dict", "OrderedDict"-less Python-like kind names: "None", "bool", "int", "float", "str",
  // "bytes", "list", "tuple", "dict", "set", "global", "object", "tensor", "storage".
  std::string_view KindName() const;
  // A one-line description: "int 3", "str 'cpu'", "tensor float32 [64]", "dict (2 entries)",
  // "object torch.optim.adam.Adam", …
  std::string Describe(const struct TorchFile& file) const;
};

struct TorchFile {
  std::string path;
  std::string format;     // "zip" or "legacy"
  int protocol = 0;       // of the main pickle (0-5; 0 or 1 when no PROTO opcode)
  bool big_endian = false;
  std::vector<TorchStorage> storages;
  std::vector<TorchTensor> tensors;
  std::deque<PickleValue> values;  // every node; values' pointers stay valid
  const PickleValue* root = nullptr;
};

struct TorchReadLimits {
  std::uint64_t max_file_bytes = std::uint64_t{64} << 30;     // the file itself
  std::uint64_t max_inflated_bytes = std::uint64_t{8} << 30;  // all deflated members, inflated
  std::uint64_t max_values = std::uint64_t{1} << 23;          // pickle values (nodes) and stack entries
  int max_depth = 512;                                        // nesting of containers
};

// Reads and checks `path`. Errors as in the file comment, each naming `path`.
util::Result<std::unique_ptr<TorchFile>> ReadTorchFile(const std::string& path, const TorchReadLimits& limits = {});
// The same on bytes in memory; `name` stands for the file in messages.
util::Result<std::unique_ptr<TorchFile>> ParseTorchFile(std::vector<std::uint8_t> bytes, const std::string& name,
                                                        const TorchReadLimits& limits = {});

// Where a state_dict sits in a checkpoint, the way the references' loaders look for it: the
// top-level dict's "model_state", "state_dict", "model_state_dict" or "model" entry when it is a
// dict holding tensors, else the top level itself.
struct StateDictView {
  std::string where;  // "model_state", "" for the top level
  std::vector<std::pair<std::string, const TorchTensor*>> tensors;  // in file order
  std::vector<std::string> not_tensors;  // "name: <Describe>" of the state_dict's other entries
  std::vector<std::string> others;       // "key: <Describe>" of the checkpoint's other top-level entries
};
// Errors: kParseError naming the file when no dict of string keys holding a tensor is found.
util::Result<StateDictView> FindStateDict(const TorchFile& file);

}  // namespace posevote::io
