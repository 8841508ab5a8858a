// synth/dataset.h: the written dataset passes BopDataset's validation, its gt info
// agrees with its masks, objects occlude each other, and the same seed gives byte-identical
// files whatever the renderer's thread count. The output folder: a non-empty one is refused
// unless --overwrite or --resume, a second writer is refused by the lock, a run resumed from
// its record ends byte-identical to an uninterrupted one, and readers refuse an incomplete one.
#include "posevote/synth/dataset.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <unistd.h>

#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <opencv2/core.hpp>

#include "posevote/io/bop.h"
#include "posevote/io/dataset_record.h"
#include "posevote/io/keypoints.h"
#include "posevote/util/check.h"
#include "posevote/util/files.h"

namespace posevote::synth {
namespace {
namespace fs = std::filesystem;

fs::path TempFolder() {
  std::string pattern = (fs::temp_directory_path() / "posevote_synth_test_XXXXXX").string();
  PV_CHECK(mkdtemp(pattern.data()) != nullptr);
  return pattern;
}

std::string Bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

SyntheticDatasetOptions SmallOptions() {
  SyntheticDatasetOptions options;
  options.num_scenes = 2;
  options.frames_per_scene = 3;
  options.width = 160;
  options.height = 120;
  options.seed = 5;
  options.min_objects = 4;
  return options;
}

TEST(SynthDatasetTest, WritesAValidDatasetWhoseGtInfoMatchesTheMasks) {
  const fs::path root = TempFolder();
  util::Result<SyntheticDatasetSummary> summary = GenerateSyntheticDataset(root, SmallOptions());
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_EQ(summary->num_frames, 6);
  EXPECT_GE(summary->num_objects, 5);

  util::Result<io::BopDataset> dataset = io::BopDataset::Open(root);
  ASSERT_TRUE(dataset.ok()) << dataset.status().ToString();
  io::BopValidateOptions validate;
  validate.decode_images = true;
  validate.check_masks = true;
  validate.load_models = true;
  const util::Diagnostics diagnostics = io::ValidateDataset(*dataset, validate);
  EXPECT_FALSE(diagnostics.has_errors()) << diagnostics.ToString();

  int symmetric = 0, asymmetric = 0;
  for (const auto& [id, info] : dataset->model_infos()) {
    (info.symmetric() ? symmetric : asymmetric)++;
    util::Result<io::KeypointSet> keypoints =
        io::ReadKeypointsJson(root / "models" / ("obj_00000" + std::to_string(id) + "_keypoints.json"));
    ASSERT_TRUE(keypoints.ok()) << keypoints.status().ToString();
    EXPECT_EQ(keypoints->keypoints.rows(), 8);
  }
  EXPECT_GE(symmetric, 2);
  EXPECT_GE(asymmetric, 2);

  int occluded = 0, instances = 0, holes = 0;
  for (const int scene : dataset->scene_ids()) {
    const std::vector<int> im_ids = dataset->ImageIds(scene).value();
    for (const int im_id : im_ids) {
      util::Result<io::BopFrame> frame = dataset->LoadFrame(scene, im_id, {true, true, true, true});
      ASSERT_TRUE(frame.ok()) << frame.status().ToString();
      holes += frame->depth.total() - cv::countNonZero(frame->depth);
      for (std::size_t g = 0; g < frame->info.ground_truth.size(); ++g) {
        const io::BopGtInfo& info = frame->info.ground_truth[g].info.value();
        ++instances;
        EXPECT_GE(info.visib_fract, 0.0);
        EXPECT_LE(info.visib_fract, 1.0);
        EXPECT_EQ(info.px_count_visib, cv::countNonZero(frame->masks_visib[g]));
        EXPECT_GE(info.px_count_all, cv::countNonZero(frame->masks[g]));
        EXPECT_LE(info.px_count_valid, cv::countNonZero(frame->masks[g]));
        EXPECT_DOUBLE_EQ(info.visib_fract, info.px_count_all ? double(info.px_count_visib) / info.px_count_all : 0.0);
        // The visible part lies inside the silhouette.
        EXPECT_EQ(cv::countNonZero(frame->masks_visib[g] & ~frame->masks[g]), 0);
        const bool inside = info.bbox_obj[0] >= 0 && info.bbox_obj[1] >= 0 &&
                            info.bbox_obj[0] + info.bbox_obj[2] < 160 && info.bbox_obj[1] + info.bbox_obj[3] < 120;
        if (inside && info.px_count_all == cv::countNonZero(frame->masks[g])) {
          occluded += info.visib_fract < 0.9 ? 1 : 0;
        }
      }
    }
  }
  EXPECT_GT(instances, 20);
  EXPECT_GT(occluded, 0) << "no object is occluded by another in any frame";
  EXPECT_GT(holes, 0) << "the sensor model should leave holes";
  fs::remove_all(root);
}

TEST(SynthDatasetTest, SameSeedGivesByteIdenticalFilesForAnyThreadCount) {
  const fs::path a = TempFolder(), b = TempFolder(), c = TempFolder();
  SyntheticDatasetOptions options = SmallOptions();
  options.num_scenes = 1;
  ASSERT_TRUE(GenerateSyntheticDataset(a, options).ok());
  options.num_threads = 3;
  ASSERT_TRUE(GenerateSyntheticDataset(b, options).ok());
  options.seed = 6;
  ASSERT_TRUE(GenerateSyntheticDataset(c, options).ok());
  int files = 0, differ_with_other_seed = 0;
  for (const auto& entry : fs::recursive_directory_iterator(a)) {
    if (!entry.is_regular_file()) continue;
    const fs::path relative = fs::relative(entry.path(), a);
    EXPECT_EQ(Bytes(entry.path()), Bytes(b / relative)) << relative;
    differ_with_other_seed += Bytes(entry.path()) != Bytes(c / relative) ? 1 : 0;
    ++files;
  }
  EXPECT_GT(files, 30);
  EXPECT_GT(differ_with_other_seed, 10);
  for (const fs::path& p : {a, b, c}) fs::remove_all(p);
}

TEST(SynthDatasetTest, RejectsBadOptions) {
  SyntheticDatasetOptions options = SmallOptions();
  options.frames_per_scene = 0;
  EXPECT_EQ(GenerateSyntheticDataset(fs::temp_directory_path() / "unused", options).status().code(),
            util::StatusCode::kInvalidArgument);
  options = SmallOptions();
  options.models_dir = "/nonexistent/models";
  EXPECT_EQ(GenerateSyntheticDataset(fs::temp_directory_path() / "posevote_synth_unused", options).status().code(),
            util::StatusCode::kNotFound);
  fs::remove_all(fs::temp_directory_path() / "posevote_synth_unused");
}

bool Contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// Every regular file under `root`, relative, with its bytes.
std::map<std::string, std::string> Files(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (entry.is_regular_file()) files[fs::relative(entry.path(), root).string()] = Bytes(entry.path());
  }
  return files;
}

TEST(SynthDatasetTest, NonEmptyFolderIsRefusedUnlessOverwrite) {
  const fs::path root = TempFolder();
  std::ofstream(root / "notes.txt") << "mine\n";
  SyntheticDatasetOptions options = SmallOptions();
  options.num_scenes = 1;
  options.frames_per_scene = 1;
  const util::Status refused = GenerateSyntheticDataset(root, options).status();
  EXPECT_EQ(refused.code(), util::StatusCode::kAlreadyExists) << refused.ToString();
  EXPECT_TRUE(Contains(refused.message(), root.string() + ": the output folder is not empty (1 entries: notes.txt)"))
      << refused.message();
  EXPECT_TRUE(Contains(refused.message(), "--overwrite") && Contains(refused.message(), "--resume")) << refused.message();
  EXPECT_FALSE(fs::exists(root / "camera.json"));
  EXPECT_FALSE(fs::exists(root / io::kDatasetRecordFile));

  // --overwrite: a 2-scene dataset replaced by a 1-scene one; what synth does not write stays.
  options.output = SyntheticOutputMode::kOverwrite;
  options.num_scenes = 2;
  ASSERT_TRUE(GenerateSyntheticDataset(root, options).ok());
  ASSERT_TRUE(fs::exists(root / "test" / "000001"));
  options.num_scenes = 1;
  options.seed = 9;
  ASSERT_TRUE(GenerateSyntheticDataset(root, options).ok());
  EXPECT_FALSE(fs::exists(root / "test" / "000001")) << "a scene of the overwritten dataset is left";
  EXPECT_EQ(Bytes(root / "notes.txt"), "mine\n");
  util::Result<std::optional<io::DatasetRecord>> record = io::ReadDatasetRecord(root);
  ASSERT_TRUE(record.ok()) << record.status().ToString();
  ASSERT_TRUE(record->has_value());
  EXPECT_TRUE((*record)->complete);
  EXPECT_EQ((*record)->scenes_done, 1);
  EXPECT_EQ((*record)->arguments.at("seed"), "9");
  EXPECT_EQ((*record)->generator, "posevote synth");
  EXPECT_TRUE(io::BopDataset::Open(root).ok());
  fs::remove_all(root);
}

TEST(SynthDatasetTest, ResumeFinishesAnInterruptedRunByteForByte) {
  const fs::path whole = TempFolder(), cut = TempFolder();
  SyntheticDatasetOptions options = SmallOptions();  // 2 scenes × 3 frames
  ASSERT_TRUE(GenerateSyntheticDataset(whole, options).ok());
  const std::map<std::string, std::string> expected = Files(whole);

  // The state a run stopped in scene 1 leaves: scene 0 finished, two images of scene 1, no
  // scene files, no targets, the record after scene 0.
  fs::copy(whole, cut, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
  for (const char* file : {"test/000001/scene_camera.json", "test/000001/scene_gt.json", "test/000001/scene_gt_info.json",
                           "test/000001/rgb/000002.png", "test/000001/depth/000002.png", "test_targets_bop19.json"}) {
    ASSERT_TRUE(fs::remove(cut / file)) << file;
  }
  io::DatasetRecord record = io::ReadDatasetRecord(whole).value().value();
  record.complete = false;
  record.scenes_done = 1;
  ASSERT_TRUE(io::WriteDatasetRecord(cut, record).ok());

  // Readers refuse it, naming the record and what is missing.
  const util::Status open = io::BopDataset::Open(cut).status();
  EXPECT_EQ(open.code(), util::StatusCode::kFailedPrecondition) << open.ToString();
  EXPECT_TRUE(Contains(open.message(), (cut / "posevote_dataset.json").string() +
                                           ": the dataset is incomplete: posevote synth wrote 1 of 2 scenes"))
      << open.message();
  EXPECT_TRUE(Contains(open.message(), "--resume")) << open.message();
  // Not without --resume or --overwrite; not with other arguments.
  EXPECT_EQ(GenerateSyntheticDataset(cut, options).status().code(), util::StatusCode::kAlreadyExists);
  SyntheticDatasetOptions other = options;
  other.output = SyntheticOutputMode::kResume;
  other.seed = 6;
  const util::Status mismatch = GenerateSyntheticDataset(cut, other).status();
  EXPECT_EQ(mismatch.code(), util::StatusCode::kInvalidArgument) << mismatch.ToString();
  EXPECT_TRUE(Contains(mismatch.message(), "posevote_dataset.json: --resume with other arguments: seed was '5', now '6'"))
      << mismatch.message();

  options.output = SyntheticOutputMode::kResume;
  options.num_threads = 2;  // not an argument of the dataset
  util::Result<SyntheticDatasetSummary> resumed = GenerateSyntheticDataset(cut, options);
  ASSERT_TRUE(resumed.ok()) << resumed.status().ToString();
  EXPECT_EQ(resumed->scenes_kept, 1);
  EXPECT_EQ(resumed->num_frames, 3);
  EXPECT_EQ(Files(cut), expected) << "the resumed dataset differs from the uninterrupted one";
  // Resuming a complete dataset writes no scene.
  resumed = GenerateSyntheticDataset(cut, options);
  ASSERT_TRUE(resumed.ok()) << resumed.status().ToString();
  EXPECT_EQ(resumed->scenes_kept, 2);
  EXPECT_EQ(resumed->num_frames, 0);
  EXPECT_EQ(Files(cut), expected);
  // A non-empty folder without a record has nothing to resume.
  ASSERT_TRUE(fs::remove(cut / io::kDatasetRecordFile));
  EXPECT_EQ(GenerateSyntheticDataset(cut, options).status().code(), util::StatusCode::kAlreadyExists);
  for (const fs::path& p : {whole, cut}) fs::remove_all(p);
}

TEST(SynthDatasetTest, ASecondWriterIsRefusedByTheLock) {
  const fs::path root = TempFolder();
  util::Result<util::FileLock> held = util::FileLock::Acquire(root / ".posevote_synth.lock");
  ASSERT_TRUE(held.ok()) << held.status().ToString();
  SyntheticDatasetOptions options = SmallOptions();
  for (const SyntheticOutputMode mode : {SyntheticOutputMode::kNew, SyntheticOutputMode::kOverwrite}) {
    options.output = mode;
    const util::Status refused = GenerateSyntheticDataset(root, options).status();
    EXPECT_EQ(refused.code(), util::StatusCode::kFailedPrecondition) << refused.ToString();
    EXPECT_TRUE(Contains(refused.message(), root.string() + ": another writer is writing this dataset (")) << refused.message();
    EXPECT_TRUE(Contains(refused.message(), "locked by another process (pid " + std::to_string(::getpid()) + ")"))
        << refused.message();
  }
  EXPECT_FALSE(fs::exists(root / "camera.json"));
  held = util::Status(util::StatusCode::kInternal, "released");  // the lock goes with the object
  options.output = SyntheticOutputMode::kNew;
  options.num_scenes = 1;
  options.frames_per_scene = 1;
  EXPECT_TRUE(GenerateSyntheticDataset(root, options).ok()) << "the lock file alone counts as empty";
  fs::remove_all(root);
}

// io/dataset_record.h: a record that is not one is an error naming the file and the field.
TEST(SynthDatasetTest, BadRecordsAreNamed) {
  const fs::path root = TempFolder();
  const std::string file = (root / io::kDatasetRecordFile).string();
  const std::string good =
      R"({"format": "posevote_dataset", "version": 1, "generator": "posevote synth", "posevote_version": "0", )"
      R"("arguments": {"seed": "1"}, "scenes_total": 2, "scenes_done": 2, "complete": true})";
  std::ofstream(file) << good;
  ASSERT_TRUE(io::ReadDatasetRecord(root).ok());
  struct Case {
    std::string from, to, expected;
  };
  const std::vector<Case> cases = {
      {"\"complete\": true", "\"complete\": \"yes\"", "key complete: expected true or false, got a string"},
      {"\"version\": 1", "\"version\": 2", "key version: version 2 is not known to this posevote (reads 1)"},
      {"\"posevote_dataset\"", "\"bop\"", "key format: expected \"posevote_dataset\", got \"bop\""},
      {"\"seed\": \"1\"", "\"seed\": 1", "key arguments.seed: expected a string, got"},
      {"\"scenes_done\": 2", "\"scenes_done\": 3", "key scenes_done: expected 0 to scenes_total (2), got 3"},
      {", \"complete\": true", "", "complete"},
      {"}", "", "invalid JSON"},
  };
  for (const Case& c : cases) {
    std::string text = good;
    const std::size_t at = text.rfind(c.from);
    ASSERT_NE(at, std::string::npos) << c.from;
    text.replace(at, c.from.size(), c.to);
    std::ofstream(file, std::ios::trunc) << text;
    const util::Status status = io::ReadDatasetRecord(root).status();
    EXPECT_EQ(status.code(), util::StatusCode::kParseError) << c.to << ": " << status.ToString();
    EXPECT_TRUE(Contains(status.message(), file)) << status.message();
    EXPECT_TRUE(Contains(status.message(), c.expected)) << status.message();
    // BopDataset::Open reports the same error.
    EXPECT_EQ(io::BopDataset::Open(root).status().message(), status.message());
  }
  fs::remove_all(root);
}

}  // namespace
}  // namespace posevote::synth
