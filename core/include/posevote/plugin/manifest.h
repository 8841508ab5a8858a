// Plugin manifests: what a plugin library registers, described in a file beside it so that the
// plugins can be listed and configs validated without opening the library (docs/plugins.md,
// "Manifests").
//
// libposevote_<family>.so has libposevote_<family>.manifest.yaml beside it, written at build time
// by posevote_plugin_manifest from the library's own registration (the tool opens the library it
// just built, reads its ABI record and every PluginInfo, and writes them with the file's SHA-256).
// The file is YAML:
//
//   posevote_plugin_manifest: 1
//   library: libposevote_voting.so          # the file name it describes
//   sha256: 3a7bd3e2...                     # of the library file
//   abi: {abi_version: 3, cxx11_abi: 1, sizeof_string: 32, sizeof_registry: 24,
//         sizeof_plugin_info: 120, sizeof_config_node: 176, compiler: "12.2.0", family: voting}
//   plugins:
//     voter/wvwv:
//       description: weighted vector-wise voting [DFTr]
//       schema:
//         params:
//           top_k: {type: int, default: 0, min: 0, help: ..., int32: true}
//           robust: {type: map, default: {...}, nested: {params: {...}}}
//       capabilities:                        # a stage's PluginInfo::capabilities (plugin.h)
//         requires: [offsets]
//         provides: [keypoints, keypoint_covariance]
//         rules:                             # optional: words added by a param's value
//           - {param: center, is: "true", provides: [center]}
//           - {param: directions_only, is_not: "true", provides: [offset_magnitude]}
//
// Every field of config::ParamSpec is written (type as ParamTypeName, default, required, min,
// max, unit, help, choices, kind, int32, nested) and read back exactly: a schema read from a
// manifest validates, fills and describes params as the library's own does. `capabilities` is
// written for a plugin that declares them (the stages); a plugin without it (a non-stage plugin,
// or a manifest written before capabilities were recorded) reads as Capabilities::declared false,
// and check-config says that its stage's links were not checked.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/config/schema.h"
#include "posevote/plugin/abi.h"
#include "posevote/util/status.h"

namespace posevote::plugin {

inline constexpr int kManifestFormat = 1;

struct ManifestAbi {
  std::uint32_t abi_version = 0;
  std::uint32_t cxx11_abi = 0;
  std::uint32_t sizeof_string = 0;
  std::uint32_t sizeof_registry = 0;
  std::uint32_t sizeof_plugin_info = 0;
  std::uint32_t sizeof_config_node = 0;
  std::string compiler;
  std::string family;

  static ManifestAbi From(const PosevotePluginAbi& abi);
  // A record pointing into this object (valid while it lives), for AbiMismatch.
  PosevotePluginAbi View() const;
};

struct ManifestPlugin {
  std::string key;
  std::string description;
  std::shared_ptr<const config::ParamSchema> schema;  // never null
  Capabilities capabilities;                          // declared false when the manifest has none
};

struct Manifest {
  std::string library;  // file name of the library it describes
  std::string sha256;   // hex digest of that file
  ManifestAbi abi;
  std::vector<ManifestPlugin> plugins;  // sorted by key
};

// libposevote_x.so → libposevote_x.manifest.yaml, in the same folder.
std::string ManifestPathFor(const std::string& library_path);

// A schema as the manifest writes it ({params: {...}, allow_unknown_keys: true}), and back.
// SchemaFromNode's errors are kParseError naming `path` (dotted, as in the file) and the field.
config::ConfigNode SchemaToNode(const config::ParamSchema& schema);
// Capabilities as the manifest writes them ({requires: [...], provides: [...], rules: [...]}).
config::ConfigNode CapabilitiesToNode(const Capabilities& capabilities);
util::Result<std::shared_ptr<const config::ParamSchema>> SchemaFromNode(const config::ConfigNode& node,
                                                                        const std::string& path);

std::string EmitManifest(const Manifest& manifest);
// Parses manifest text; errors are kParseError, "manifest '<source>': <where>: <what>".
util::Result<Manifest> ParseManifest(std::string_view text, const std::string& source);
// Reads and parses a manifest file (at most 16 MiB); a missing file is kNotFound.
util::Result<Manifest> ReadManifest(const std::string& path);

}  // namespace posevote::plugin
