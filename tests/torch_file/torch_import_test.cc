// Reference checkpoints as PyTorch writes them, imported into the full-size networks (torch
// builds). make_torch_files.py from-keys writes, with Debian's python3-torch, files with every
// tensor of the reference state_dicts (tests/data/reference_keys/) at their real shapes:
//   dftr_released.pth  DFTr (released variant) training checkpoint, zip format, Adam state, amp
//   ffb6d.pth          FFB6D training checkpoint, zip format
//   ffb6d_dp_half.pth  FFB6D bare state_dict of a DataParallel model in float16
//   pvn3d.pth          PVN3D training checkpoint in the legacy (PyTorch < 1.6) format
// Each is imported strictly by Network::ImportReferenceStateDict; every tensor the network got is
// compared bit for bit (CRC-32 of its elements) with what PyTorch wrote, by the manifest beside
// the file. Also: io::TorchFile records → at::Tensor for every dtype, and posevote's own
// checkpoints (torch::pickle_save) through the same reader.
#include <torch/torch.h>

#include <gtest/gtest.h>
#include <zlib.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "../network/network_test_util.h"
#include "posevote/io/torch_file.h"
#include "posevote/nn/network.h"
#include "posevote/util/strings.h"

namespace posevote {
namespace {

namespace fs = std::filesystem;
using nn_test::MakeNet;
using nn_test::NetConfig;

const fs::path kFull = fs::path(POSEVOTE_TORCH_FILES_DIR) / "full";
const fs::path kSmall = fs::path(POSEVOTE_SOURCE_DIR) / "tests/torch_file/data";

// path → "dtype shape crc32=… bytes=…" of the manifest's tensor rows.
std::map<std::string, std::string> ManifestTensors(const fs::path& pth) {
  fs::path manifest = pth;
  manifest.replace_extension(".manifest.tsv");
  std::ifstream in(manifest);
  EXPECT_TRUE(in.good()) << manifest;
  std::map<std::string, std::string> out;
  std::string line;
  while (std::getline(in, line)) {
    const auto parts = util::Split(line, '\t');
    if (parts.size() == 3 && parts[1] == "tensor") out[parts[0]] = parts[2];
  }
  return out;
}

std::string Describe(const at::Tensor& tensor) {
  at::Tensor t = tensor.contiguous();
  std::string dtype;
  switch (t.scalar_type()) {
    case at::kFloat: dtype = "float32"; break;
    case at::kDouble: dtype = "float64"; break;
    case at::kHalf: dtype = "float16"; break;
    case at::kBFloat16: dtype = "bfloat16"; break;
    case at::kChar: dtype = "int8"; break;
    case at::kShort: dtype = "int16"; break;
    case at::kInt: dtype = "int32"; break;
    case at::kLong: dtype = "int64"; break;
    case at::kByte: dtype = "uint8"; break;
    case at::kBool: dtype = "bool"; break;
    default: dtype = "?"; break;
  }
  std::vector<std::string> dims;
  for (std::int64_t d : t.sizes()) dims.push_back(std::to_string(d));
  const std::size_t bytes = static_cast<std::size_t>(t.numel()) * t.element_size();
  char crc[16];
  std::snprintf(crc, sizeof crc, "%08lx", crc32(0L, static_cast<const Bytef*>(t.data_ptr()), static_cast<uInt>(bytes)));
  return dtype + " " + (dims.empty() ? "scalar" : util::Join(dims, "x")) + " crc32=" + crc +
         " bytes=" + std::to_string(bytes);
}

struct Case {
  std::string file;
  std::string config;
  std::vector<std::string> overrides;
  std::string format;     // ImportReport::format
  std::string state_at;   // ImportReport::state_dict_at
  std::string prefix;     // manifest path prefix of the state_dict's tensors
  bool half = false;      // the file holds float16: compare our float32 tensor rounded back
  std::size_t skipped = 0;
};

void ExpectImportBitExact(const Case& c) {
  SCOPED_TRACE(c.file);
  const fs::path path = kFull / c.file;
  auto net = MakeNet(NetConfig(c.config, c.overrides));
  ASSERT_NE(net, nullptr);
  auto report = net->ImportReferenceStateDict(path.string());
  ASSERT_TRUE(report.ok()) << report.status().message();
  EXPECT_TRUE(report->complete()) << report->Summary();
  EXPECT_EQ(report->format, c.format);
  EXPECT_EQ(report->state_dict_at, c.state_at);
  EXPECT_EQ(report->loaded.size(), net->NamedTensors().size());
  EXPECT_EQ(report->skipped.size(), c.skipped) << report->Summary();
  if (c.state_at != "the top level") {
    const std::string others = util::Join(report->other_entries, "; ");
    EXPECT_NE(others.find("epoch: int 9"), std::string::npos) << others;
    EXPECT_NE(others.find("optimizer_state: dict (2 entries)"), std::string::npos) << others;
  }
  // Every tensor of ours equals, bit for bit, the reference tensor mapped to it.
  const std::map<std::string, at::Tensor> ours = net->NamedTensors();
  const auto expected = ManifestTensors(path);
  std::size_t compared = 0;
  for (const auto& [manifest_path, detail] : expected) {
    if (!manifest_path.starts_with(c.prefix)) continue;
    std::string name = manifest_path.substr(c.prefix.size());
    if (name.starts_with("module.")) name.erase(0, 7);
    std::string mapped;
    for (const std::string& candidate : nn::ReferenceNameCandidates(name)) {
      if (ours.count(candidate)) {
        mapped = candidate;
        break;
      }
    }
    if (mapped.empty()) continue;  // a skipped reference tensor
    at::Tensor t = ours.at(mapped);
    if (c.half && t.is_floating_point()) t = t.to(at::kHalf);
    EXPECT_EQ(Describe(t), detail) << name << " → " << mapped;
    ++compared;
  }
  EXPECT_GE(compared, ours.size());
}

TEST(TorchImport, ReleasedDftrTrainingCheckpoint) {
  ExpectImportBitExact({"dftr_released.pth", "dftr-released.yaml", {}, "zip, pickle protocol 2", "'model_state'",
                        "model_state/", false, 2});
}

TEST(TorchImport, Ffb6dTrainingCheckpoint) {
  ExpectImportBitExact({"ffb6d.pth", "ffb6d.yaml", {}, "zip, pickle protocol 2", "'model_state'", "model_state/", false, 2});
}

TEST(TorchImport, Ffb6dDataParallelFloat16StateDict) {
  ExpectImportBitExact({"ffb6d_dp_half.pth", "ffb6d.yaml", {}, "zip, pickle protocol 2", "the top level", "", true, 2});
}

TEST(TorchImport, Pvn3dLegacyFormatTrainingCheckpoint) {
  ExpectImportBitExact({"pvn3d.pth", "pvn3d.yaml", {}, "legacy, pickle protocol 2", "'model_state'", "model_state/", false, 8});
}

TEST(TorchImport, EveryDtypeBecomesTheTensorPyTorchWrote) {
  auto file = io::ReadTorchFile((kSmall / "values_p4.pth").string());
  ASSERT_TRUE(file.ok()) << file.status().ToString();
  const auto expected = ManifestTensors(kSmall / "values_p4.pth");
  std::size_t compared = 0;
  for (const auto& [key, value] : (*file)->root->entries) {
    if (value->kind != io::PickleValue::Kind::kTensor) continue;
    const at::Tensor t = nn::TensorFromRecord(**file, (*file)->tensors[static_cast<std::size_t>(value->index)]);
    EXPECT_EQ(Describe(t), expected.at(key->text)) << key->text;
    ++compared;
  }
  EXPECT_EQ(compared, 17u);
}

TEST(TorchImport, NanWeightsAreRefusedNamingTheTensor) {
  const fs::path dir = fs::temp_directory_path() / "posevote_torch_import_nan";
  fs::create_directories(dir);
  auto net = MakeNet(NetConfig("dftr-tiny.yaml"));
  ASSERT_NE(net, nullptr);
  const fs::path good = dir / "good.pt";
  ASSERT_TRUE(net->Save(good.string()).ok());
  ASSERT_TRUE(net->Load(good.string()).ok()) << "posevote's own checkpoints read through io::ReadTorchFile";
  {
    torch::NoGradGuard no_grad;
    net->NamedTensors().begin()->second.view(-1)[0] = std::numeric_limits<float>::quiet_NaN();
  }
  const fs::path bad = dir / "nan.pt";
  ASSERT_TRUE(net->Save(bad.string()).ok());
  const util::Status s = net->Load(bad.string());
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("NaN or Inf"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(net->NamedTensors().begin()->first), std::string::npos) << s.message();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace posevote
