// The .npy / .npz readers (io/npy.h) on files real numpy wrote: make_npy_files.py writes them into
// this build (the npy_files fixture) with a manifest of every array (dtype, shape, and the elements
// exactly: floats as hex), which the test compares with what posevote reads; then the damaged and
// unsupported files it also writes, each with the error code and the text the message must hold.
#include "posevote/io/npy.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "posevote/util/strings.h"

namespace posevote::io {
namespace {

namespace fs = std::filesystem;

const fs::path kFiles = fs::path(POSEVOTE_NPY_FILES_DIR);

std::vector<std::vector<std::string>> ReadTsv(const fs::path& path) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> rows;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty()) rows.push_back(util::Split(line, '\t'));
  }
  return rows;
}

// The manifest's expectation of one array against what was read.
void ExpectArray(const NpyArray& a, const std::vector<std::string>& row) {
  const std::string where = row[0] + " " + row[1];
  EXPECT_EQ(NpyDTypeName(a.dtype), row[2]) << where;
  std::vector<std::int64_t> shape;
  if (!row[3].empty()) {
    for (const std::string& d : util::Split(row[3], ',')) shape.push_back(std::stoll(d));
  }
  ASSERT_EQ(a.shape, shape) << where;
  ASSERT_EQ(a.data.size(), static_cast<std::size_t>(a.numel() * NpyDTypeSize(a.dtype))) << where;
  const std::vector<std::string> values = row.size() > 4 && !row[4].empty() ? util::Split(row[4], ' ') : std::vector<std::string>{};
  ASSERT_EQ(static_cast<std::int64_t>(values.size()), a.numel()) << where;
  for (std::int64_t i = 0; i < a.numel(); ++i) {
    if (a.is_float()) {
      EXPECT_EQ(a.Real(i), std::strtod(values[i].c_str(), nullptr)) << where << " element " << i;  // bit for bit
    } else {
      EXPECT_EQ(a.Integer(i), std::stoll(values[i])) << where << " element " << i;
    }
  }
}

TEST(NpyTest, ReadsEveryArrayNumpyWrote) {
  const auto rows = ReadTsv(kFiles / "good.tsv");
  ASSERT_GT(rows.size(), 30u) << "run make_npy_files.py (the npy_files fixture) first";
  std::map<std::string, NpzFile> archives;
  int arrays = 0;
  for (const auto& row : rows) {
    ASSERT_GE(row.size(), 4u);
    const fs::path path = kFiles / row[0];
    if (row[0].ends_with(".npy")) {
      auto a = ReadNpy(path);
      ASSERT_TRUE(a.ok()) << a.status().ToString();
      ExpectArray(*a, row);
      ++arrays;
      continue;
    }
    if (!archives.count(row[0])) {
      auto npz = ReadNpz(path);
      ASSERT_TRUE(npz.ok()) << npz.status().ToString();
      archives.emplace(row[0], std::move(npz).value());
    }
    if (row[1].empty()) continue;  // an archive without arrays
    const NpyArray* a = archives.at(row[0]).Find(row[1]);
    ASSERT_NE(a, nullptr) << row[0] << " has no " << row[1] << "; it has " << archives.at(row[0]).Names();
    ExpectArray(*a, row);
    ++arrays;
  }
  EXPECT_GT(arrays, 30);
  // Archive order is numpy's (the keyword order), without ".npy".
  EXPECT_EQ(archives.at("stored.npz").arrays.front().first, "f4_2d");
  EXPECT_EQ(archives.at("stored.npz").arrays.size(), archives.at("deflated.npz").arrays.size());
  EXPECT_TRUE(archives.at("empty.npz").arrays.empty());
  EXPECT_EQ(archives.at("empty.npz").Names(), "none");
}

TEST(NpyTest, FortranOrderIsReadInCOrder) {
  auto c = ReadNpy(kFiles / "i4_fortran_2d.npy");  // numpy: np.arange(12).reshape(3, 4), Fortran order
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  ASSERT_EQ(c->shape, (std::vector<std::int64_t>{3, 4}));
  for (int i = 0; i < 12; ++i) EXPECT_EQ(c->Integer(i), i);
  EXPECT_EQ(c->ShapeText(), "(3, 4)");
}

TEST(NpyTest, DamagedAndUnsupportedFilesNameTheFileAndWhatWasExpected) {
  const auto rows = ReadTsv(kFiles / "bad.tsv");
  ASSERT_GT(rows.size(), 15u);
  for (const auto& row : rows) {
    ASSERT_EQ(row.size(), 3u);
    const fs::path path = kFiles / row[0];
    const util::Status s = row[0].ends_with(".npz") ? ReadNpz(path).status() : ReadNpy(path).status();
    EXPECT_FALSE(s.ok()) << row[0];
    EXPECT_EQ(std::string(util::StatusCodeName(s.code())), row[1]) << row[0] << ": " << s.ToString();
    EXPECT_NE(s.message().find(row[2]), std::string::npos) << row[0] << ": " << s.message();
    EXPECT_NE(s.message().find(path.string()), std::string::npos) << row[0] << ": " << s.message();
  }
}

TEST(NpyTest, MissingFilesAndLimits) {
  EXPECT_EQ(ReadNpz(kFiles / "absent.npz").status().code(), util::StatusCode::kNotFound);
  EXPECT_EQ(ReadNpy(kFiles).status().code(), util::StatusCode::kInvalidArgument);  // a folder
  NpyReadLimits small;
  small.max_file_bytes = 100;
  const util::Status big = ReadNpz(kFiles / "stored.npz", small).status();
  EXPECT_EQ(big.code(), util::StatusCode::kInvalidArgument);
  EXPECT_NE(big.message().find("NpyReadLimits::max_file_bytes"), std::string::npos) << big.message();
  NpyReadLimits no_inflate;
  no_inflate.max_inflated_bytes = 10;
  const util::Status inflate = ReadNpz(kFiles / "deflated.npz", no_inflate).status();
  EXPECT_EQ(inflate.code(), util::StatusCode::kInvalidArgument);
  EXPECT_NE(inflate.message().find("NpyReadLimits::max_inflated_bytes"), std::string::npos) << inflate.message();
  // Stored members are views and need no inflate budget.
  EXPECT_TRUE(ReadNpz(kFiles / "stored.npz", no_inflate).ok());
}

TEST(NpyTest, ArbitraryBytesAreErrorsNotCrashes) {
  // Every prefix of a valid file, and every single-byte corruption of its header.
  std::ifstream in(kFiles / "f8_3d.npy", std::ios::binary);
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ASSERT_GT(bytes.size(), 128u);
  for (std::size_t n = 0; n < bytes.size(); ++n) EXPECT_FALSE(ParseNpy(bytes.data(), n, "prefix").ok()) << n;
  for (std::size_t at = 0; at < 128; ++at) {
    std::vector<std::uint8_t> b = bytes;
    b[at] = static_cast<std::uint8_t>(b[at] ^ 0x5a);
    (void)ParseNpy(b.data(), b.size(), "flipped");  // must return, whatever it returns
  }
}

}  // namespace
}  // namespace posevote::io
