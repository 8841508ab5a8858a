// The zip archive reader (zip.h).
#include "zip.h"

#include <zlib.h>

#include <algorithm>

namespace posevote::io::internal {

bool StartsLikeZip(const std::vector<std::uint8_t>& bytes) {
  return bytes.size() >= 4 && LoadLe(bytes.data(), 4) == 0x04034b50;
}

util::Result<std::vector<ZipMember>> ReadZipDirectory(const std::vector<std::uint8_t>& b, const std::string& what) {
  const auto bad = [&](const std::string& why) { return util::ParseError(what + ": damaged zip archive (" + why + ")"); };
  const std::size_t n = b.size();
  if (n < 22) return bad("shorter than an end record");
  std::size_t eocd = std::string::npos;
  const std::size_t lowest = n > 22 + 65535 ? n - 22 - 65535 : 0;
  for (std::size_t i = n - 22 + 1; i-- > lowest;) {
    if (LoadLe(&b[i], 4) == 0x06054b50) {
      eocd = i;
      break;
    }
  }
  if (eocd == std::string::npos) return bad("no end-of-central-directory record: truncated?");
  std::uint64_t count = LoadLe(&b[eocd + 10], 2);
  std::uint64_t cd_size = LoadLe(&b[eocd + 12], 4);
  std::uint64_t cd_offset = LoadLe(&b[eocd + 16], 4);
  if (count == 0xFFFF || cd_size == 0xFFFFFFFF || cd_offset == 0xFFFFFFFF) {
    if (eocd < 20 || LoadLe(&b[eocd - 20], 4) != 0x07064b50) return bad("zip64 values without a zip64 locator");
    const std::uint64_t at = LoadLe(&b[eocd - 20 + 8], 8);
    if (at > n || n - at < 56 || LoadLe(&b[at], 4) != 0x06064b50) return bad("zip64 end record out of place");
    count = LoadLe(&b[at + 32], 8);
    cd_size = LoadLe(&b[at + 40], 8);
    cd_offset = LoadLe(&b[at + 48], 8);
  }
  if (cd_offset > n || cd_size > n - cd_offset) return bad("central directory out of the file");
  if (count > cd_size / 46) return bad(std::to_string(count) + " entries cannot fit the central directory");
  std::vector<ZipMember> members;
  std::size_t p = cd_offset;
  const std::size_t cd_end = cd_offset + cd_size;
  for (std::uint64_t i = 0; i < count; ++i) {
    if (cd_end - p < 46 || LoadLe(&b[p], 4) != 0x02014b50) return bad("central directory entry " + std::to_string(i));
    ZipMember m;
    m.flags = static_cast<std::uint16_t>(LoadLe(&b[p + 8], 2));
    m.method = static_cast<std::uint16_t>(LoadLe(&b[p + 10], 2));
    m.crc = static_cast<std::uint32_t>(LoadLe(&b[p + 16], 4));
    m.compressed = LoadLe(&b[p + 20], 4);
    m.size = LoadLe(&b[p + 24], 4);
    const std::size_t name_len = LoadLe(&b[p + 28], 2), extra_len = LoadLe(&b[p + 30], 2),
                      comment_len = LoadLe(&b[p + 32], 2);
    m.local_offset = LoadLe(&b[p + 42], 4);
    if (cd_end - p - 46 < name_len + extra_len + comment_len) return bad("central directory entry " + std::to_string(i) + " overruns");
    m.name.assign(reinterpret_cast<const char*>(&b[p + 46]), name_len);
    // zip64 extra field: the 8-byte values of whichever fields are 0xFFFFFFFF, in this order.
    std::size_t e = p + 46 + name_len;
    const std::size_t e_end = e + extra_len;
    while (e_end - e >= 4) {
      const std::uint64_t id = LoadLe(&b[e], 2), len = LoadLe(&b[e + 2], 2);
      if (e_end - e - 4 < len) break;
      if (id == 1) {
        std::size_t q = e + 4;
        for (std::uint64_t* field : {&m.size, &m.compressed, &m.local_offset}) {
          if (*field != 0xFFFFFFFF) continue;
          if (e + 4 + len - q < 8) return bad("short zip64 field of " + m.name);
          *field = LoadLe(&b[q], 8);
          q += 8;
        }
      }
      e += 4 + len;
    }
    members.push_back(std::move(m));
    p += 46 + name_len + extra_len + comment_len;
  }
  return members;
}

util::Result<ZipMemberBytes> ReadZipMember(const std::shared_ptr<const std::vector<std::uint8_t>>& file,
                                           const ZipMember& m, const std::string& what, std::uint64_t& inflate_budget,
                                           std::string_view budget_name) {
  const std::vector<std::uint8_t>& b = *file;
  const std::string which = what + ": member '" + m.name + "'";
  const auto bad = [&](const std::string& why) { return util::ParseError(which + ": " + why); };
  if (m.flags & 1) return util::FailedPrecondition(which + " is encrypted");
  if (m.local_offset > b.size() || b.size() - m.local_offset < 30 || LoadLe(&b[m.local_offset], 4) != 0x04034b50) {
    return bad("no local header at offset " + std::to_string(m.local_offset));
  }
  const std::size_t data = m.local_offset + 30 + LoadLe(&b[m.local_offset + 26], 2) + LoadLe(&b[m.local_offset + 28], 2);
  if (data > b.size() || m.compressed > b.size() - data) return bad("data past the end of the file (truncated?)");
  ZipMemberBytes out;
  if (m.method == 0) {
    if (m.compressed != m.size) return bad("stored with two different sizes");
    out.buffer = file;
    out.begin = data;
    out.size = static_cast<std::size_t>(m.size);
  } else if (m.method == 8) {
    if (m.size > inflate_budget) {
      return util::InvalidArgument(which + " inflates to " + std::to_string(m.size) +
                                   " bytes, over what is left of " + std::string(budget_name) + " (" +
                                   std::to_string(inflate_budget) + ")");
    }
    inflate_budget -= m.size;
    // One spare output byte: a stream longer than its declared size is caught, not cut.
    auto inflated = std::make_shared<std::vector<std::uint8_t>>(static_cast<std::size_t>(m.size) + 1);
    z_stream z{};
    if (inflateInit2(&z, -MAX_WBITS) != Z_OK) return util::Internal(which + ": zlib initialisation failed");
    const std::uint8_t* in = &b[data];
    std::uint64_t in_left = m.compressed;
    std::uint8_t* dst = inflated->data();
    std::uint64_t out_left = inflated->size();
    constexpr std::uint64_t kChunk = std::uint64_t{1} << 30;
    int rc = Z_OK;
    while (rc == Z_OK) {
      if (z.avail_in == 0 && in_left > 0) {
        z.next_in = const_cast<Bytef*>(in);
        z.avail_in = static_cast<uInt>(std::min(in_left, kChunk));
        in += z.avail_in;
        in_left -= z.avail_in;
      }
      if (z.avail_out == 0 && out_left > 0) {
        z.next_out = dst;
        z.avail_out = static_cast<uInt>(std::min(out_left, kChunk));
        dst += z.avail_out;
        out_left -= z.avail_out;
      }
      rc = inflate(&z, Z_NO_FLUSH);  // Z_BUF_ERROR: no progress possible (input ended early)
    }
    const std::uint64_t produced = z.total_out;
    inflateEnd(&z);
    if (rc != Z_STREAM_END || produced != m.size) return bad("deflated data is damaged or not of its declared size");
    inflated->resize(static_cast<std::size_t>(m.size));
    out.buffer = std::move(inflated);
    out.size = static_cast<std::size_t>(m.size);
  } else {
    return util::FailedPrecondition(which + " uses zip compression method " + std::to_string(m.method) +
                                    " (stored and deflated are supported)");
  }
  // CRC-32 over the member, as zip readers check it.
  const std::uint8_t* p = out.buffer->data() + out.begin;
  const uLong crc = crc32_z(crc32_z(0L, Z_NULL, 0), p, out.size);
  if (static_cast<std::uint32_t>(crc) != m.crc) return bad("CRC-32 mismatch (the file is damaged)");
  return out;
}

}  // namespace posevote::io::internal
