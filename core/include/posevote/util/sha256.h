// SHA-256 (FIPS 180-4), for identifying files: a plugin manifest records the hash of its
// library, and the loader compares it before the library is opened (docs/plugins.md).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "posevote/util/status.h"

namespace posevote::util {

// Incremental hashing: Update any number of times, then HexDigest once.
class Sha256 {
 public:
  Sha256();
  void Update(const void* data, std::size_t size);
  void Update(std::string_view bytes) { Update(bytes.data(), bytes.size()); }
  // The 64 lowercase hex digits of the digest (what `sha256sum` prints). Ends the hashing.
  std::string HexDigest();

 private:
  void Block(const std::uint8_t* block);
  std::array<std::uint32_t, 8> state_;
  std::array<std::uint8_t, 64> buffer_{};
  std::size_t buffered_ = 0;
  std::uint64_t total_bytes_ = 0;
};

// The hex digest of `bytes`.
std::string Sha256Hex(std::string_view bytes);
// The hex digest of the file at `path`, read in blocks. kIoError naming the file.
Result<std::string> Sha256OfFile(const std::filesystem::path& path);

}  // namespace posevote::util
