// Private helpers of the io module: the one zip archive reader, behind torch.save's zip format
// (torch_file.cc) and numpy's .npz (npy.cc). It reads the central directory (zip64 records
// accepted) and then one member at a time, stored or deflated, checking every offset and size
// against the archive and each member's CRC-32. It is a parser of untrusted bytes: errors name the
// archive (`what`) and the member.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "posevote/util/status.h"

namespace posevote::io::internal {

// The unsigned little-endian integer of the n ≤ 8 bytes at p.
inline std::uint64_t LoadLe(const std::uint8_t* p, int n) {
  std::uint64_t v = 0;
  for (int i = n - 1; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

// Whether `bytes` starts with a zip local file header ("PK\3\4").
bool StartsLikeZip(const std::vector<std::uint8_t>& bytes);

// One central-directory entry.
struct ZipMember {
  std::string name;
  std::uint16_t method = 0;  // 0 stored, 8 deflated
  std::uint16_t flags = 0;
  std::uint32_t crc = 0;
  std::uint64_t compressed = 0;
  std::uint64_t size = 0;
  std::uint64_t local_offset = 0;
};

// The central directory of `archive`, in its order. Errors: kParseError "WHAT: damaged zip
// archive (why)" for a missing or truncated end record, a directory out of the file, an entry
// that overruns it.
util::Result<std::vector<ZipMember>> ReadZipDirectory(const std::vector<std::uint8_t>& archive, const std::string& what);

// The bytes of one member: a view into the archive when stored, an inflated copy when deflated.
struct ZipMemberBytes {
  std::shared_ptr<const std::vector<std::uint8_t>> buffer;
  std::size_t begin = 0;
  std::size_t size = 0;
  const std::uint8_t* data() const { return buffer->data() + begin; }
};

// Member `m` of `archive`, its CRC-32 checked. `inflate_budget` is what deflated members may still
// inflate to (decreased by this member's size). Errors, each naming WHAT and the member:
// kParseError (no local header, data past the end, damaged deflate stream, CRC-32 mismatch),
// kFailedPrecondition (encrypted, a compression method other than stored and deflated),
// kInvalidArgument (over the budget; the message names `budget_name`, the limit it comes from).
util::Result<ZipMemberBytes> ReadZipMember(const std::shared_ptr<const std::vector<std::uint8_t>>& archive,
                                           const ZipMember& m, const std::string& what, std::uint64_t& inflate_budget,
                                           std::string_view budget_name);

}  // namespace posevote::io::internal
