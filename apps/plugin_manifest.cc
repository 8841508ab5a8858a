// posevote_plugin_manifest: writes the manifest of a plugin library (plugin/manifest.h).
//
//   posevote_plugin_manifest LIBRARY MANIFEST          open LIBRARY, write what it registers
//   posevote_plugin_manifest --rehash MANIFEST LIBRARY  only update the manifest's sha256 to LIBRARY's
//
// The first form runs at build time right after each plugin library is linked
// (posevote_add_plugin_library's POST_BUILD step); it reads the manifest it wrote back and
// refuses one that does not describe the same schemas. The second runs at install time, after
// `cmake --install` has rewritten the installed library's RPATH (or stripped it): it opens
// nothing. Exit status 0, or 1 with a message naming the file.
#include <cstring>
#include <iostream>
#include <string>

#include "posevote/config/node.h"
#include "posevote/plugin/loader.h"
#include "posevote/plugin/manifest.h"
#include "posevote/util/files.h"
#include "posevote/util/sha256.h"

namespace {

using namespace posevote;

int Fail(const util::Status& status) {
  std::cerr << "posevote_plugin_manifest: error: " << status.message() << "\n";
  return 1;
}

int Write(const std::string& library, const std::string& manifest_path) {
  util::Result<plugin::Manifest> manifest = plugin::MakeManifest(library);
  if (!manifest.ok()) return Fail(manifest.status());
  const std::string text = plugin::EmitManifest(*manifest);
  util::Result<plugin::Manifest> read_back = plugin::ParseManifest(text, manifest_path);
  if (!read_back.ok()) return Fail(read_back.status());
  if (plugin::EmitManifest(*read_back) != text) {
    return Fail(util::Internal("manifest '" + manifest_path + "' of '" + library +
                               "' does not read back as written (a schema the manifest format cannot hold)"));
  }
  const util::Status written = util::WriteFileAtomically(manifest_path, text);
  return written.ok() ? 0 : Fail(written);
}

int Rehash(const std::string& manifest_path, const std::string& library) {
  util::Result<plugin::Manifest> manifest = plugin::ReadManifest(manifest_path);
  if (!manifest.ok()) return Fail(manifest.status());
  util::Result<std::string> hash = util::Sha256OfFile(library);
  if (!hash.ok()) return Fail(hash.status());
  manifest->sha256 = *hash;
  const util::Status written = util::WriteFileAtomically(manifest_path, plugin::EmitManifest(*manifest));
  return written.ok() ? 0 : Fail(written);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 4 && std::strcmp(argv[1], "--rehash") == 0) return Rehash(argv[2], argv[3]);
  if (argc == 3 && argv[1][0] != '-') return Write(argv[1], argv[2]);
  std::cerr << "usage: posevote_plugin_manifest LIBRARY MANIFEST\n"
               "       posevote_plugin_manifest --rehash MANIFEST LIBRARY\n";
  return 2;
}
