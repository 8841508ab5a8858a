// Network checkpoints, the reference state_dict import and the component registry (network.h).
#include <torch/serialize.h>
#include <torch/torch.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>
#include <set>
#include <sstream>

#include "posevote/io/torch_file.h"
#include "posevote/nn/network.h"
#include "posevote/plugin/loader.h"
#include "posevote/util/diagnostics.h"
#include "posevote/util/files.h"
#include "posevote/util/strings.h"

namespace posevote::nn {

namespace {

constexpr const char* kFormat = "posevote-checkpoint-1";

std::string ShapeText(const at::Tensor& t) {
  std::vector<std::string> dims;
  for (std::int64_t d : t.sizes()) dims.push_back(std::to_string(d));
  return "[" + util::Join(dims, ", ") + "]";
}

at::ScalarType ScalarTypeOf(io::TorchDType dtype) {
  switch (dtype) {
    case io::TorchDType::kFloat32: return at::kFloat;
    case io::TorchDType::kFloat64: return at::kDouble;
    case io::TorchDType::kFloat16: return at::kHalf;
    case io::TorchDType::kBFloat16: return at::kBFloat16;
    case io::TorchDType::kInt8: return at::kChar;
    case io::TorchDType::kInt16: return at::kShort;
    case io::TorchDType::kInt32: return at::kInt;
    case io::TorchDType::kInt64: return at::kLong;
    case io::TorchDType::kUInt8: return at::kByte;
    case io::TorchDType::kBool: return at::kBool;
    case io::TorchDType::kComplex64: return at::kComplexFloat;
    case io::TorchDType::kComplex128: return at::kComplexDouble;
  }
  return at::kFloat;
}

}  // namespace

at::Tensor TensorFromRecord(const io::TorchFile& file, const io::TorchTensor& record) {
  const io::TorchStorage& storage = file.storages[static_cast<std::size_t>(record.storage)];
  at::Tensor bytes = at::empty({static_cast<std::int64_t>(storage.nbytes)}, at::kByte);
  if (storage.nbytes > 0) std::memcpy(bytes.data_ptr(), storage.data(), storage.nbytes);
  return bytes.view(ScalarTypeOf(record.dtype)).as_strided(record.shape, record.strides, record.offset).clone();
}

namespace {

// A floating tensor holding NaN or Inf: the file is damaged or its training diverged.
bool NotFinite(const at::Tensor& t) {
  return (t.is_floating_point() || t.is_complex()) && t.numel() > 0 && !at::isfinite(t).all().item<bool>();
}

util::Status NotFiniteError(const std::string& where, const std::string& name) {
  return util::InvalidArgument(where + ": tensor '" + name +
                               "' holds NaN or Inf (the first such tensor; a damaged file or a diverged training run)");
}

// The first top-level key whose YAML differs between two config texts ("" if none).
std::string FirstDifference(const std::string& a, const std::string& b) {
  util::Diagnostics diagnostics;
  auto na = config::ParseYamlString(a, "checkpoint", diagnostics);
  auto nb = config::ParseYamlString(b, "config", diagnostics);
  if (!na || !nb || !na->is_map() || !nb->is_map()) return "(unparsable config)";
  for (const auto& e : nb->entries()) {
    const config::ConfigNode* other = na->Find(e.key);
    if (other == nullptr) return e.key + " (missing in the checkpoint)";
    if (config::EmitYamlInline(*other) != config::EmitYamlInline(e.value)) {
      return e.key + " (checkpoint: " + config::EmitYamlInline(*other) +
             "; this config: " + config::EmitYamlInline(e.value) + ")";
    }
  }
  for (const auto& e : na->entries()) {
    if (nb->Find(e.key) == nullptr) return e.key + " (only in the checkpoint)";
  }
  return "";
}

std::string ListFew(const std::vector<std::string>& names, std::size_t most = 12) {
  std::vector<std::string> head(names.begin(), names.begin() + std::min(most, names.size()));
  std::string s = util::Join(head, ", ");
  if (names.size() > most) s += ", … (" + std::to_string(names.size() - most) + " more)";
  return s;
}

}  // namespace

util::Status Network::Save(const std::string& path) const {
  c10::impl::GenericDict dict(c10::StringType::get(), c10::AnyType::get());
  dict.insert(std::string("format"), std::string(kFormat));
  dict.insert(std::string("config"), config_text_);
  c10::Dict<std::string, at::Tensor> tensors;
  for (const auto& [name, t] : NamedTensors()) tensors.insert(name, t.detach().to(at::kCPU).contiguous());
  dict.insert(std::string("tensors"), tensors);
  std::vector<char> bytes;
  try {
    bytes = torch::pickle_save(c10::IValue(dict));
  } catch (const std::exception& e) {
    return util::Internal("checkpoint '" + path + "': serialising failed: " + e.what());
  }
  // A temporary beside the target, fsync'ed, then renamed: never half a checkpoint (util/files.h).
  const util::Status written = util::WriteFileAtomically(path, std::string_view(bytes.data(), bytes.size()));
  if (!written.ok()) return util::IoError("checkpoint '" + path + "': " + written.message());
  return util::Status();
}

util::Status Network::Load(const std::string& path) {
  auto file = io::ReadTorchFile(path);
  if (!file.ok()) return file.status();
  const std::string where = "checkpoint '" + path + "'";
  const io::PickleValue* root = (*file)->root;
  if (!root->is_dict()) return util::ParseError(where + ": not a posevote checkpoint (top level is " + root->Describe(**file) + ")");
  const io::PickleValue* format = root->Find("format");
  if (format == nullptr || !format->is_string() || format->text != kFormat) {
    return util::ParseError(where + ": not a posevote checkpoint (no format '" + std::string(kFormat) +
                            "'; for a reference PyTorch checkpoint use weights_format: reference or posevote weights import)");
  }
  const io::PickleValue* config = root->Find("config");
  const io::PickleValue* tensors = root->Find("tensors");
  if (config == nullptr || !config->is_string() || tensors == nullptr || !tensors->is_dict()) {
    return util::ParseError(where + ": malformed (needs 'config' text and a 'tensors' dict)");
  }
  if (config->text != config_text_ && config->text != ConfigTextAs(config->text)) {
    return util::InvalidArgument(where + " belongs to a different network: " + FirstDifference(config->text, config_text_));
  }
  std::vector<std::pair<std::string, at::Tensor>> entries;
  for (const auto& [key, value] : tensors->entries) {
    if (!key->is_string()) return util::ParseError(where + " 'tensors' has a key that is not a string");
    if (value->kind != io::PickleValue::Kind::kTensor) return util::ParseError(where + " 'tensors'['" + key->text + "'] is not a tensor");
    entries.emplace_back(key->text, TensorFromRecord(**file, (*file)->tensors[static_cast<std::size_t>(value->index)]));
    if (NotFinite(entries.back().second)) return NotFiniteError(where, key->text);
  }
  std::map<std::string, at::Tensor> ours = NamedTensors();
  std::vector<std::string> missing, unexpected, mismatched;
  std::set<std::string> seen;
  for (const auto& [name, t] : entries) {
    auto it = ours.find(name);
    if (it == ours.end()) {
      unexpected.push_back(name);
    } else if (it->second.sizes() != t.sizes() || it->second.scalar_type() != t.scalar_type()) {
      mismatched.push_back(name + " " + ShapeText(t) + " vs ours " + ShapeText(it->second));
    }
    seen.insert(name);
  }
  for (const auto& [name, t] : ours) {
    if (!seen.count(name)) missing.push_back(name);
  }
  if (!missing.empty() || !unexpected.empty() || !mismatched.empty()) {
    std::string msg = where + ": tensors do not match the network";
    if (!missing.empty()) msg += "; missing: " + ListFew(missing);
    if (!unexpected.empty()) msg += "; unexpected: " + ListFew(unexpected);
    if (!mismatched.empty()) msg += "; shape or type mismatch: " + ListFew(mismatched);
    return util::InvalidArgument(msg);
  }
  at::NoGradGuard no_grad;
  for (const auto& [name, t] : entries) ours.at(name).copy_(t);
  return util::Status();
}

// ---- reference import ---------------------------------------------------------------------

std::string Network::ImportReport::Summary() const {
  std::ostringstream s;
  if (!format.empty()) s << "format: " << format << "\n";
  if (!state_dict_at.empty()) s << "state_dict: " << state_dict_at << "\n";
  for (const std::string& e : other_entries) s << "also in the checkpoint (not needed): " << e << "\n";
  for (const std::string& n : missing) s << "missing (no reference tensor): " << n << "\n";
  for (const std::string& n : unexpected) s << "unexpected (no counterpart): " << n << "\n";
  for (const std::string& n : mismatched) s << "shape mismatch: " << n << "\n";
  s << loaded.size() << " loaded, " << missing.size() << " missing, " << unexpected.size() << " unexpected, "
    << mismatched.size() << " mismatched, " << skipped.size() << " skipped";
  return s.str();
}

util::Result<Network::ImportReport> Network::ImportReferenceStateDict(const std::string& path, bool allow_partial) {
  auto file = io::ReadTorchFile(path);
  if (!file.ok()) return file.status();
  const std::string where = "state_dict '" + path + "'";
  auto view = io::FindStateDict(**file);
  if (!view.ok()) return view.status();
  std::vector<std::pair<std::string, at::Tensor>> entries;
  for (const auto& [name, record] : view->tensors) {
    entries.emplace_back(name, TensorFromRecord(**file, *record));
    if (NotFinite(entries.back().second)) return NotFiniteError(where, name);
  }
  auto report = ImportReferenceTensors(entries, where, allow_partial);
  if (!report.ok()) return report.status();
  for (const std::string& o : view->not_tensors) report->skipped.push_back(o + " (not a tensor)");
  report->format = (*file)->format + ", pickle protocol " + std::to_string((*file)->protocol);
  report->state_dict_at = view->where.empty() ? "the top level" : "'" + view->where + "'";
  report->other_entries = view->others;
  return report;
}

util::Result<Network::ImportReport> Network::ImportReferenceTensors(
    const std::vector<std::pair<std::string, at::Tensor>>& entries, const std::string& where, bool allow_partial) {
  ImportReport report;
  std::map<std::string, at::Tensor> ours = NamedTensors();
  std::map<std::string, std::pair<std::string, at::Tensor>> assigned;  // ours → (reference name, tensor)
  for (const auto& [raw_name, t] : entries) {
    std::string name = raw_name;
    if (name.starts_with("module.")) name = name.substr(7);  // DataParallel
    if (const std::string reason = ReferenceNameSkipped(name); !reason.empty()) {
      report.skipped.push_back(raw_name + " (" + reason + ")");
      continue;
    }
    const std::vector<std::string> candidates = ReferenceNameCandidates(name);
    if (candidates.empty()) {
      report.unexpected.push_back(raw_name);
      continue;
    }
    // The first meaning this network has (DFTr's and FFB6D's fusion lists share names).
    std::string mapped = candidates.front();
    for (const std::string& c : candidates) {
      if (ours.count(c)) {
        mapped = c;
        break;
      }
    }
    auto it = ours.find(mapped);
    if (it == ours.end()) {
      report.unexpected.push_back(raw_name + " (→ " + mapped + ", which this network does not have)");
      continue;
    }
    if (it->second.sizes() != t.sizes()) {
      report.mismatched.push_back(raw_name + " → " + mapped + ": reference " + ShapeText(t) + " vs ours " +
                                  ShapeText(it->second));
      continue;
    }
    auto prev = assigned.find(mapped);
    if (prev != assigned.end()) {
      // A module shared in the reference (PSPNet's `final`) is saved under each of its names.
      if (at::equal(prev->second.second.to(at::kFloat), t.to(at::kFloat))) {
        report.skipped.push_back(raw_name + " (same tensor as " + prev->second.first + ", shared module)");
      } else {
        report.mismatched.push_back(raw_name + " → " + mapped + ": differs from " + prev->second.first +
                                    ", which maps to the same tensor");
      }
      continue;
    }
    assigned.emplace(mapped, std::make_pair(raw_name, t));
  }
  for (const auto& [name, t] : ours) {
    if (!assigned.count(name)) report.missing.push_back(name);
  }
  if (!report.complete() && !allow_partial) {
    return util::InvalidArgument(where + " does not match this network:\n" + report.Summary());
  }
  at::NoGradGuard no_grad;
  for (const auto& [name, source] : assigned) {
    at::Tensor& dst = ours.at(name);
    dst.copy_(source.second.to(dst.scalar_type()));
    report.loaded.push_back(name);
  }
  return report;
}

// ---- the component registry ------------------------------------------------------------------

namespace {
std::mutex& RegistryMutex() {
  static std::mutex m;
  return m;
}
const plugin::Registry* g_override = nullptr;
}  // namespace

void SetComponentRegistry(const plugin::Registry* registry) {
  std::lock_guard<std::mutex> lock(RegistryMutex());
  g_override = registry;
}

util::Result<const plugin::Registry*> ComponentRegistry() {
  std::lock_guard<std::mutex> lock(RegistryMutex());
  if (g_override != nullptr) return g_override;
  static plugin::Registry* registry = nullptr;
  static util::Status status;
  if (registry == nullptr && status.ok()) {
    // Leaked on purpose: plugin objects created from it may outlive any static destructor order.
    auto* r = new plugin::Registry();
    static plugin::Loader loader;
    util::Status s = loader.LoadFolders(plugin::PluginSearchPath({}), *r);
    // A library that failed to load does not stop the others; only a registry without any
    // learned component is an error.
    if (r->Keys("backbone").empty()) {
      status = util::NotFound("no backbone plugins found on the plugin search path (" +
                              util::Join(plugin::PluginSearchPath({}), ":") + ")" +
                              (s.ok() ? std::string() : "; loading reported: " + s.message()));
      delete r;
    } else {
      registry = r;
    }
  }
  if (!status.ok()) return status;
  return static_cast<const plugin::Registry*>(registry);
}

}  // namespace posevote::nn
