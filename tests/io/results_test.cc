// Tests of io/results.h: BOP'19 result CSVs, their bit-exact round trip (metres in memory,
// millimetres in the file), a file in bop_toolkit's own style, and reader errors with
// file:line:column and the field name.
#include "posevote/io/results.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>

#include "io_test_util.h"

namespace posevote::io {
namespace {

using testing::StatusIs;
using testing::TempDir;
using testing::WriteFile;
using util::StatusCode;

bool BitEqual(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

std::vector<BopResult> RandomResults(unsigned seed, int count) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(-1, 1);
  std::vector<BopResult> results;
  for (int i = 0; i < count; ++i) {
    BopResult r;
    r.scene_id = 48 + i / 10;
    r.im_id = i / 3;
    r.obj_id = 1 + i % 21;
    r.score = std::abs(uniform(rng));
    const Eigen::Quaterniond q =
        Eigen::Quaterniond(uniform(rng), uniform(rng), uniform(rng), uniform(rng)).normalized();
    r.cam_from_obj.rotation = q.toRotationMatrix();
    r.cam_from_obj.translation = Eigen::Vector3d(uniform(rng) * 0.3, uniform(rng) * 0.3, 0.5 + std::abs(uniform(rng)));
    r.time_s = 0.01 * static_cast<double>(r.scene_id * 1000 + r.im_id);  // one time per image
    results.push_back(r);
  }
  // Awkward values: zero, negative zero, tiny, huge, and numbers whose ×1000 is not exact.
  results[0].cam_from_obj.translation = Eigen::Vector3d(0.0, -0.0, 1e-9);
  results[1].cam_from_obj.translation = Eigen::Vector3d(0.1, 0.7, 123456.789);
  results[2].cam_from_obj.translation = Eigen::Vector3d(1.0 / 3.0, -2e-310, 5e-324);
  results[2].score = 1e-300;
  return results;
}

TEST(ResultsTest, RoundTripIsBitExact) {
  const TempDir dir;
  const std::vector<BopResult> results = RandomResults(42, 300);
  const auto path = dir / "posevote_ycbv-test.csv";
  ASSERT_TRUE(WriteBopResults(path, results).ok());
  util::Result<std::vector<BopResult>> read = ReadBopResults(path);
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  ASSERT_EQ(read->size(), results.size());
  for (std::size_t i = 0; i < results.size(); ++i) {
    const BopResult& a = results[i];
    const BopResult& b = (*read)[i];
    ASSERT_EQ(a.scene_id, b.scene_id);
    ASSERT_EQ(a.im_id, b.im_id);
    ASSERT_EQ(a.obj_id, b.obj_id);
    ASSERT_TRUE(BitEqual(a.score, b.score)) << i;
    ASSERT_TRUE(BitEqual(a.time_s, b.time_s)) << i;
    for (int k = 0; k < 9; ++k)
      ASSERT_TRUE(BitEqual(a.cam_from_obj.rotation(k / 3, k % 3), b.cam_from_obj.rotation(k / 3, k % 3)));
    for (int k = 0; k < 3; ++k) {
      ASSERT_TRUE(BitEqual(a.cam_from_obj.translation[k], b.cam_from_obj.translation[k]))
          << i << " " << k << ": " << a.cam_from_obj.translation[k] << " vs " << b.cam_from_obj.translation[k];
    }
  }
}

TEST(ResultsTest, WritesMillimetresAndTheExactHeader) {
  BopResult r;
  r.scene_id = 48;
  r.im_id = 1;
  r.obj_id = 2;
  r.score = 0.5;
  r.cam_from_obj.translation = Eigen::Vector3d(0.1, -0.0254, 1.5);
  r.time_s = 0.125;
  util::Result<std::string> text = FormatBopResults({r});
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(*text, "scene_id,im_id,obj_id,score,R,t,time\n48,1,2,0.5,1 0 0 0 1 0 0 0 1,100 -25.4 1500,0.125\n");
}

TEST(ResultsTest, ReadsBopToolkitStyle) {
  const TempDir dir;
  // As bop_toolkit's save_bop_results writes it (Python str() of floats).
  const auto path = WriteFile(dir / "method_lmo-test.csv",
                              "scene_id,im_id,obj_id,score,R,t,time\r\n"
                              "2,3,1,0.9,0.0 -1.0 0.0 1.0 0.0 0.0 0.0 0.0 1.0,-105.35 12.5e1 1030.0,-1\r\n"
                              "2,3,5,0.1,1 0 0 0 1 0 0 0 1,0 0 0,-1\r\n\r\n");
  util::Result<std::vector<BopResult>> read = ReadBopResults(path);
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  ASSERT_EQ(read->size(), 2u);
  const BopResult& r = (*read)[0];
  EXPECT_EQ(r.scene_id, 2);
  EXPECT_EQ(r.obj_id, 1);
  EXPECT_EQ(r.cam_from_obj.rotation(0, 1), -1.0);
  EXPECT_EQ(r.cam_from_obj.rotation(1, 0), 1.0);
  // Parsed as decimal "-105.35e-3": the double nearest to −0.10535, not −105.35 / 1000.
  EXPECT_EQ(r.cam_from_obj.translation.x(), -0.10535);
  EXPECT_EQ(r.cam_from_obj.translation.y(), 0.125);
  EXPECT_EQ(r.cam_from_obj.translation.z(), 1.03);
  EXPECT_EQ(r.time_s, -1);
}

TEST(ResultsTest, ReaderErrorsNameLineColumnAndField) {
  const TempDir dir;
  const std::string header = "scene_id,im_id,obj_id,score,R,t,time\n";
  const std::string good = "1,2,3,0.5,1 0 0 0 1 0 0 0 1,1 2 3,0.1\n";
  const std::vector<testing::MalformedFile> cases = {
      {"empty", "", StatusCode::kParseError, {"empty file"}},
      {"header", "scene_id,im_id,obj_id,score,R,t\n" + good, StatusCode::kParseError, {":1:", "expected the header"}},
      {"fields",
       header + good + "1,2,3,0.5,1 0 0 0 1 0 0 0 1,1 2 3\n",
       StatusCode::kParseError,
       {":3:", "expected 7 comma-separated fields", "got 6"}},
      {"short_r",
       header + "1,2,3,0.5,1 0 0 0 1 0 0 0,1 2 3,0.1\n",
       StatusCode::kParseError,
       {":2:11:", "field R: expected 9 numbers, got 8"}},
      {"bad_t",
       header + "1,2,3,0.5,1 0 0 0 1 0 0 0 1,1 x 3,0.1\n",
       StatusCode::kParseError,
       {":2:31:", "field t: not a number: 'x'"}},
      {"negative_id",
       header + "-1,2,3,0.5,1 0 0 0 1 0 0 0 1,1 2 3,0.1\n",
       StatusCode::kParseError,
       {":2:1:", "field scene_id: expected a non-negative integer, got '-1'"}},
      {"float_obj",
       header + "1,2,3.0,0.5,1 0 0 0 1 0 0 0 1,1 2 3,0.1\n",
       StatusCode::kParseError,
       {":2:5:", "field obj_id"}},
      {"nan_score",
       header + "1,2,3,nan,1 0 0 0 1 0 0 0 1,1 2 3,0.1\n",
       StatusCode::kInvalidArgument,
       {":2:7:", "field score: non-finite value 'nan'"}},
      {"two_scores",
       header + "1,2,3,0.5 0.6,1 0 0 0 1 0 0 0 1,1 2 3,0.1\n",
       StatusCode::kParseError,
       {":2:7:", "field score: expected 1 number, got 2"}},
      {"times",
       header + good + "1,2,4,0.5,1 0 0 0 1 0 0 0 1,1 2 3,0.2\n",
       StatusCode::kInvalidArgument,
       {":3:", "field time", "scene 1 image 2 has time 0.2 here but 0.1 on line 2"}},
  };
  testing::ExpectMalformed(dir, ".csv", cases, [](const auto& path) { return ReadBopResults(path); });
  EXPECT_TRUE(StatusIs(ReadBopResults(dir / "none.csv").status(), StatusCode::kNotFound, {"none.csv"}));
}

// R must be a rotation. The lines are CSV text as bop_toolkit's load_bop_results reads it (which
// checks nothing about R): full-precision R as its save_bop_results writes it, R rounded to a
// few decimals by other writers, and R = 0, a scaled R, a reflection and a shear, which must be
// refused with their line.
TEST(ResultsTest, RotationsAreCheckedWithTheLinesPrecision) {
  const std::string header = "scene_id,im_id,obj_id,score,R,t,time\n";
  const auto line = [](const std::string& r) { return "1,2,3,0.5," + r + ",1 2 3,0.1\n"; };
  // A rotation by 30° about z, then about x, written three ways.
  const Eigen::Matrix3d rotation = (Eigen::AngleAxisd(0.5235987755982988, Eigen::Vector3d::UnitZ()) *
                                    Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitX()))
                                       .toRotationMatrix();
  const auto written = [&](const char* format) {
    std::string r;
    for (int k = 0; k < 9; ++k) {
      char number[64];
      std::snprintf(number, sizeof(number), format, rotation(k / 3, k % 3));
      r += (k == 0 ? "" : " ") + std::string(number);
    }
    return r;
  };
  for (const char* format : {"%.17g", "%.8f", "%.6f", "%.4f", "%.3e"}) {
    util::Result<std::vector<BopResult>> read = ParseBopResults(header + line(written(format)), "r.csv");
    ASSERT_TRUE(read.ok()) << format << ": " << read.status().ToString();
    EXPECT_LT((read->front().cam_from_obj.rotation - rotation).cwiseAbs().maxCoeff(), 1e-3) << format;
  }
  // Rounded to 6 decimals, the entries of RᵀR − I reach a few 1e-6: more than a fixed 1e-6.
  util::Result<std::vector<BopResult>> six = ParseBopResults(header + line(written("%.6f")), "r.csv");
  ASSERT_TRUE(six.ok());
  const Eigen::Matrix3d r6 = six->front().cam_from_obj.rotation;
  EXPECT_GT((r6.transpose() * r6 - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-7);

  const struct {
    const char* name;
    std::string r;
    std::vector<std::string> parts;
  } refused[] = {
      {"zero", "0 0 0 0 0 0 0 0 0", {"r.csv:3:11:", "field R: not a rotation", "differs from the identity by 1 "}},
      {"scaled", "2 0 0 0 2 0 0 0 2", {"r.csv:3:11:", "field R: not a rotation", "by 3 ", "det(R) = 8"}},
      {"slightly_scaled", "1.0001 0 0 0 1.0001 0 0 0 1.0001", {"r.csv:3:11:", "not a rotation", "4 decimal places"}},
      {"reflection", "1 0 0 0 1 0 0 0 -1", {"r.csv:3:11:", "field R: not a rotation: det(R) = -1 (a reflection)"}},
      {"reflection_full_precision",
       written("%.17g").substr(0, written("%.17g").rfind(' ') + 1) + "-" +
           written("%.17g").substr(written("%.17g").rfind(' ') + 1),
       {"r.csv:3:11:", "field R: not a rotation"}},
      {"shear", "1 0.01 0 0 1 0 0 0 1", {"r.csv:3:11:", "field R: not a rotation", "by 0.01 ", "written exactly"}},
      {"singular", "1 0 0 0 1 0 0 0 0", {"r.csv:3:11:", "field R: not a rotation", "det(R) = 0"}},
      {"rounded_too_far_off",
       "1.000003 0 0 0 1 0 0 0 1",
       {"r.csv:3:11:", "field R: not a rotation", "6 decimal places"}},
  };
  for (const auto& c : refused) {
    const util::Result<std::vector<BopResult>> read =
        ParseBopResults(header + line("1 0 0 0 1 0 0 0 1") + line(c.r), "r.csv");
    EXPECT_TRUE(StatusIs(read.status(), StatusCode::kInvalidArgument, c.parts))
        << c.name << ": " << read.status().ToString();
  }
}

TEST(ResultsTest, WriterRejectsWhatBopRejects) {
  std::vector<BopResult> results = RandomResults(1, 4);
  results[1].im_id = results[0].im_id;
  results[1].scene_id = results[0].scene_id;
  results[1].time_s = results[0].time_s + 1;
  EXPECT_TRUE(StatusIs(FormatBopResults(results).status(), StatusCode::kInvalidArgument, {"one time per image"}));
  results = RandomResults(1, 4);
  results[3].score = std::nan("");
  EXPECT_TRUE(StatusIs(FormatBopResults(results).status(), StatusCode::kInvalidArgument, {"result 3", "non-finite"}));
}

TEST(ResultsTest, FileName) {
  EXPECT_EQ(*BopResultsFileName("posevote", "ycbv", "test"), "posevote_ycbv-test.csv");
  EXPECT_EQ(*BopResultsFileName("posevote", "tless", "test", "primesense"), "posevote_tless-test-primesense.csv");
  EXPECT_TRUE(
      StatusIs(BopResultsFileName("pose_vote", "ycbv", "test").status(), StatusCode::kInvalidArgument, {"'_'"}));
  EXPECT_FALSE(BopResultsFileName("posevote", "", "test").ok());
}

}  // namespace
}  // namespace posevote::io
