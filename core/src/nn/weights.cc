// Network checkpoints, the reference state_dict import and the component registry (network.h).
#include <torch/script.h>
#include <torch/serialize.h>
#include <torch/torch.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>
#include <set>
#include <sstream>

#include "posevote/nn/network.h"
#include "posevote/plugin/loader.h"
#include "posevote/util/diagnostics.h"
#include "posevote/util/strings.h"

namespace posevote::nn {

namespace {

constexpr const char* kFormat = "posevote-checkpoint-1";

std::string ShapeText(const at::Tensor& t) {
  std::vector<std::string> dims;
  for (std::int64_t d : t.sizes()) dims.push_back(std::to_string(d));
  return "[" + util::Join(dims, ", ") + "]";
}

util::Result<std::vector<char>> ReadBytes(const std::string& path, const std::string& what) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return util::NotFound(what + " '" + path + "': no such file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return util::IoError(what + " '" + path + "': cannot open for reading");
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return util::IoError(what + " '" + path + "': read error");
  return bytes;
}

// torch::pickle_load on a torch.save / pickle_save archive. The archive is a zip file; torch's
// reader aborts on some malformed inputs instead of throwing, so the zip end record is checked
// first.
util::Result<c10::IValue> UnpickleFile(const std::string& path, const std::string& what) {
  auto bytes = ReadBytes(path, what);
  if (!bytes.ok()) return bytes.status();
  const std::vector<char>& b = *bytes;
  const auto not_archive = [&](const std::string& why) {
    return util::ParseError(what + " '" + path + "': not a torch archive (" + why +
                            "); expected a file written by torch.save or posevote");
  };
  if (b.size() < 22) return not_archive(std::to_string(b.size()) + " bytes");
  if (!(b[0] == 'P' && b[1] == 'K' && b[2] == 3 && b[3] == 4)) return not_archive("no zip header");
  // The end-of-central-directory record sits in the last 22 + 65535 bytes.
  bool found_end = false;
  const std::size_t lowest = b.size() > 22 + 65535 ? b.size() - 22 - 65535 : 0;
  for (std::size_t i = b.size() - 22 + 1; i-- > lowest;) {
    if (b[i] == 'P' && b[i + 1] == 'K' && b[i + 2] == 5 && b[i + 3] == 6) {
      found_end = true;
      break;
    }
  }
  if (!found_end) return not_archive("truncated: no zip end record");
  try {
    return torch::pickle_load(b);
  } catch (const std::exception& e) {
    std::string msg = e.what();
    if (const auto nl = msg.find('\n'); nl != std::string::npos) msg.resize(nl);
    return not_archive(msg);
  }
}

// {string: tensor} entries of a generic dict (non-tensor values are reported in `others`).
util::Status DictTensors(const c10::IValue& value, const std::string& where,
                         std::vector<std::pair<std::string, at::Tensor>>& out, std::vector<std::string>* others) {
  if (!value.isGenericDict()) return util::ParseError(where + " is not a dict (it is " + value.tagKind() + ")");
  for (const auto& entry : value.toGenericDict()) {
    if (!entry.key().isString()) return util::ParseError(where + " has a key that is not a string");
    const std::string key = entry.key().toStringRef();
    if (entry.value().isTensor()) {
      out.emplace_back(key, entry.value().toTensor());
    } else if (others != nullptr) {
      others->push_back(key);
    } else {
      return util::ParseError(where + "['" + key + "'] is not a tensor");
    }
  }
  return util::Status();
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
  // Write next to the target, then rename, so that a crash never leaves half a checkpoint.
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return util::IoError("checkpoint '" + path + "': cannot open '" + tmp + "' for writing");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) return util::IoError("checkpoint '" + path + "': write error");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return util::IoError("checkpoint '" + path + "': cannot rename '" + tmp + "': " + ec.message());
  return util::Status();
}

util::Status Network::Load(const std::string& path) {
  auto value = UnpickleFile(path, "checkpoint");
  if (!value.ok()) return value.status();
  const std::string where = "checkpoint '" + path + "'";
  if (!value->isGenericDict()) return util::ParseError(where + ": not a posevote checkpoint (top level is not a dict)");
  const c10::impl::GenericDict dict = value->toGenericDict();
  auto get = [&](const std::string& key) -> const c10::IValue* {
    auto it = dict.find(key);
    return it == dict.end() ? nullptr : &it->value();
  };
  const c10::IValue* format = get("format");
  if (format == nullptr || !format->isString() || format->toStringRef() != kFormat) {
    return util::ParseError(where + ": not a posevote checkpoint (no format '" + std::string(kFormat) +
                            "'; for a reference PyTorch state_dict use the reference import)");
  }
  const c10::IValue* config = get("config");
  const c10::IValue* tensors = get("tensors");
  if (config == nullptr || !config->isString() || tensors == nullptr) {
    return util::ParseError(where + ": malformed (needs 'config' text and 'tensors')");
  }
  if (config->toStringRef() != config_text_ && config->toStringRef() != ConfigTextAs(config->toStringRef())) {
    return util::InvalidArgument(where + " belongs to a different network: " +
                                 FirstDifference(config->toStringRef(), config_text_));
  }
  std::vector<std::pair<std::string, at::Tensor>> entries;
  if (util::Status s = DictTensors(*tensors, where + " 'tensors'", entries, nullptr); !s.ok()) return s;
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
  for (const std::string& n : missing) s << "missing (no reference tensor): " << n << "\n";
  for (const std::string& n : unexpected) s << "unexpected (no counterpart): " << n << "\n";
  for (const std::string& n : mismatched) s << "shape mismatch: " << n << "\n";
  s << loaded.size() << " loaded, " << missing.size() << " missing, " << unexpected.size() << " unexpected, "
    << mismatched.size() << " mismatched, " << skipped.size() << " skipped";
  return s.str();
}

util::Result<Network::ImportReport> Network::ImportReferenceStateDict(const std::string& path, bool allow_partial) {
  auto value = UnpickleFile(path, "state_dict");
  if (!value.ok()) return value.status();
  const std::string where = "state_dict '" + path + "'";
  c10::IValue state = *value;
  // Training checkpoints of the reference code wrap the state dict.
  if (state.isGenericDict()) {
    for (const char* key : {"model_state", "state_dict", "model"}) {
      auto dict = state.toGenericDict();
      auto it = dict.find(std::string(key));
      if (it != dict.end() && it->value().isGenericDict()) {
        state = it->value();
        break;
      }
    }
  }
  std::vector<std::pair<std::string, at::Tensor>> entries;
  std::vector<std::string> others;
  if (util::Status s = DictTensors(state, where, entries, &others); !s.ok()) return s;
  if (entries.empty()) return util::ParseError(where + ": holds no tensors");
  auto report = ImportReferenceTensors(entries, where, allow_partial);
  if (!report.ok()) return report.status();
  for (const std::string& o : others) report->skipped.push_back(o + " (not a tensor)");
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
