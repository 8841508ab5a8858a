// Issue 15: a strict import of each full-size reference network loads every tensor. The tables in
// tests/data/reference_keys/ list every parameter and buffer (name, dtype, shape, in state_dict
// order) of the state_dicts that the reference code itself wrote: DFTr as released
// (junzastar/DFTr_Voting), FFB6D (ethnhe/FFB6D) and PVN3D (ethnhe/PVN3D); each file's header names
// the module, its constructor arguments and the commit. Each table becomes zeros of those shapes and
// is imported strictly into the network of the matching shipped config (docs/network.md,
// "Importing a reference state_dict"): 0 missing, 0 unexpected, 0 mismatched, and exactly the
// documented tensors skipped.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdint>
#include <fstream>
#include <functional>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "network_test_util.h"
#include "posevote/nn/network.h"

namespace posevote {
namespace {

using nn_test::MakeNet;
using nn_test::NetConfig;

struct Row {
  std::string name;
  at::ScalarType dtype = at::kFloat;
  std::vector<std::int64_t> shape;  // empty: a scalar
};

std::string TablePath(const std::string& file) {
  return std::string(POSEVOTE_SOURCE_DIR) + "/tests/data/reference_keys/" + file;
}

// `name<TAB>dtype<TAB>shape` rows after `#` comments; shape is `64x3x7x7` or `scalar`. A malformed
// row is a test failure naming file:line.
std::vector<Row> ReadTable(const std::string& file) {
  const std::string path = TablePath(file);
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "cannot open " << path;
  std::vector<Row> rows;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.empty() || line[0] == '#') continue;
    const std::string where = path + ":" + std::to_string(number);
    const std::size_t tab1 = line.find('\t');
    const std::size_t tab2 = tab1 == std::string::npos ? tab1 : line.find('\t', tab1 + 1);
    if (tab2 == std::string::npos || line.find('\t', tab2 + 1) != std::string::npos) {
      ADD_FAILURE() << where << ": expected name<TAB>dtype<TAB>shape, got '" << line << "'";
      continue;
    }
    Row row;
    row.name = line.substr(0, tab1);
    const std::string dtype = line.substr(tab1 + 1, tab2 - tab1 - 1);
    if (dtype == "float32") {
      row.dtype = at::kFloat;
    } else if (dtype == "int64") {
      row.dtype = at::kLong;
    } else {
      ADD_FAILURE() << where << ": dtype '" << dtype << "' (expected float32 or int64)";
      continue;
    }
    const std::string shape = line.substr(tab2 + 1);
    if (shape != "scalar") {
      for (std::size_t start = 0;;) {
        const std::size_t x = shape.find('x', start);
        const std::string dim = shape.substr(start, x == std::string::npos ? std::string::npos : x - start);
        if (dim.empty() || dim.find_first_not_of("0123456789") != std::string::npos) {
          ADD_FAILURE() << where << ": shape '" << shape << "'";
          break;
        }
        row.shape.push_back(std::stoll(dim));
        if (x == std::string::npos) break;
        start = x + 1;
      }
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

// Batch-norm statistics are buffers; every other entry of these state_dicts is a parameter.
bool IsBuffer(const std::string& name) {
  for (const char* suffix : {".running_mean", ".running_var", ".num_batches_tracked"}) {
    if (name.ends_with(suffix)) return true;
  }
  return false;
}

std::int64_t Elements(const Row& row) {
  return std::accumulate(row.shape.begin(), row.shape.end(), std::int64_t{1}, std::multiplies<>());
}

struct Counts {
  std::size_t entries = 0;
  std::size_t parameter_tensors = 0;
  std::int64_t parameters = 0;  // elements, as sum(p.numel() for p in state_dict parameters)
};

Counts Count(const std::vector<Row>& rows) {
  Counts c;
  c.entries = rows.size();
  for (const Row& row : rows) {
    if (IsBuffer(row.name)) continue;
    ++c.parameter_tensors;
    c.parameters += Elements(row);
  }
  return c;
}

struct Case {
  const char* table;
  const char* config;
  std::vector<std::string> overrides;
  Counts counts;                     // of the table
  std::vector<std::string> skipped;  // reference names the import skips, in table order
  std::int64_t our_parameters;       // the table's parameters less the skipped ones
};

// The reference names in a report's `skipped` entries ("name (reason)").
std::vector<std::string> SkippedNames(const nn::Network::ImportReport& report) {
  std::vector<std::string> names;
  for (const std::string& s : report.skipped) {
    const std::size_t paren = s.find(" (");
    EXPECT_NE(paren, std::string::npos) << "a skipped entry without its reason: " << s;
    names.push_back(s.substr(0, paren));
  }
  return names;
}

void ExpectStrictImport(const Case& c) {
  SCOPED_TRACE(c.table);
  const std::vector<Row> rows = ReadTable(c.table);
  const Counts counts = Count(rows);
  EXPECT_EQ(counts.entries, c.counts.entries);
  EXPECT_EQ(counts.parameter_tensors, c.counts.parameter_tensors);
  EXPECT_EQ(counts.parameters, c.counts.parameters);

  auto net = MakeNet(NetConfig(c.config, c.overrides));
  ASSERT_NE(net, nullptr);
  EXPECT_EQ(net->num_parameters(), c.our_parameters);
  std::vector<std::pair<std::string, at::Tensor>> entries;
  entries.reserve(rows.size());
  for (const Row& row : rows)
    entries.emplace_back(row.name, at::zeros(row.shape, at::TensorOptions().dtype(row.dtype)));
  auto report = net->ImportReferenceTensors(entries, TablePath(c.table));
  ASSERT_TRUE(report.ok()) << report.status().message();
  EXPECT_TRUE(report->missing.empty()) << report->Summary();
  EXPECT_TRUE(report->unexpected.empty()) << report->Summary();
  EXPECT_TRUE(report->mismatched.empty()) << report->Summary();
  EXPECT_EQ(SkippedNames(*report), c.skipped) << report->Summary();
  EXPECT_EQ(report->loaded.size(), net->NamedTensors().size());
  EXPECT_EQ(report->loaded.size() + report->skipped.size(), rows.size());
}

// PSPNet's `final` is one module under two reference names (cnn_up_stages.2.0 and .3.1); the
// second copy is checked to be equal and skipped.
const std::vector<std::string> kSharedFinal = {"cnn_up_stages.3.1.0.weight", "cnn_up_stages.3.1.0.bias"};
constexpr std::int64_t kSharedFinalParameters = 64 * 64 + 64;

TEST(ReferenceKeys, ReleasedDftrImportsEveryTensor) {
  // configs/dftr.yaml with both blocks at the released code's variant (plugins/fusion/README.md).
  const std::string released =
      "predictor.params.fusion=["
      "{at: ds3, type: fusion/dftr, params: {dim: 2048, heads: 2, layers: 1, variant: released}}, "
      "{at: up0, type: fusion/dftr, params: {dim: 512, heads: 2, layers: 1, variant: released}}]";
  const nn::NetworkConfig config = NetConfig("dftr.yaml", {released});
  ASSERT_EQ(config.fusion.size(), 2u);
  for (const auto& block : config.fusion) EXPECT_EQ(block.params.Find("variant")->scalar(), "released");
  ExpectStrictImport({"dftr_released.tsv",
                      "dftr.yaml",
                      {released},
                      {670, 385, 138'656'245},
                      kSharedFinal,
                      138'656'245 - kSharedFinalParameters});
}

TEST(ReferenceKeys, Ffb6dImportsEveryTensor) {
  ExpectStrictImport(
      {"ffb6d.tsv", "ffb6d.yaml", {}, {684, 357, 33'857'132}, kSharedFinal, 33'857'132 - kSharedFinalParameters});
}

TEST(ReferenceKeys, Pvn3dImportsEveryTensorAndSkipsTheUnusedModules) {
  // 39 185 800 parameters in the reference's state_dict; 513 000 of them are the ResNet's ImageNet
  // fc (1000×512 + 1000), 1 430 final_seg (22×64 + 22) and 71 446 the classifier (256×256 + 256 +
  // 22×256 + 22): none of PVN3D's outputs depends on them, so posevote's PVN3D has 38 599 924.
  ExpectStrictImport({"pvn3d.tsv",
                      "pvn3d.yaml",
                      {},
                      {516, 276, 39'185'800},
                      {"cnn.model.feats.fc.weight", "cnn.model.feats.fc.bias", "cnn.model.final_seg.0.weight",
                       "cnn.model.final_seg.0.bias", "cnn.model.classifier.0.weight", "cnn.model.classifier.0.bias",
                       "cnn.model.classifier.2.weight", "cnn.model.classifier.2.bias"},
                      38'599'924});
}

TEST(ReferenceKeys, ConvWrapperBatchNormsMapUnderBothReferenceSpellings) {
  // DFTr's / FFB6D's models/pytorch_utils.py and PVN3D's etw_pytorch_utils: <conv>.normlayer.bn.*;
  // RandLA-Net's pytorch_utils: <conv>.bn.bn.*.
  EXPECT_EQ(nn::ReferenceNameMap("ds_fuse_r2p_pre_layers.0.normlayer.bn.running_var"),
            "fusion.ds3.rgb_pre.bn.running_var");
  EXPECT_EQ(nn::ReferenceNameMap("ds_fuse_r2p_pre_layers.0.bn.bn.running_var"), "fusion.ds3.rgb_pre.bn.running_var");
  EXPECT_EQ(nn::ReferenceNameCandidates("up_fuse_p2r_fuse_layers.2.normlayer.bn.weight"),
            (std::vector<std::string>{"fusion.up2.p2r_fuse.bn.weight"}));
  EXPECT_EQ(nn::ReferenceNameMap("kp_ofst_score_layer.2.normlayer.bn.bias"), "head.kp_ofst_score_layer.7.bias");
  EXPECT_EQ(nn::ReferenceNameMap("KpOF_layer.3.conv.bias"), "head.kp_ofst_layer.9.bias");
  EXPECT_EQ(nn::ReferenceNameMap("pointnet2.SA_modules.3.mlps.1.layer2.normlayer.bn.num_batches_tracked"),
            "point_backbone.SA_modules.3.mlps.1.layer2.bn.num_batches_tracked");
  EXPECT_EQ(nn::ReferenceNameMap("rndla_ds_stages.0.lfa.att_pooling_1.mlp.bn.bn.weight"),
            "point_backbone.dilated_res_blocks.0.lfa.att_pooling_1.mlp.bn.bn.weight");
  // A Seq layer's batch norm needs one of the wrappers; a bare `bn.` is no reference name.
  EXPECT_EQ(nn::ReferenceNameMap("rgbd_seg_layer.0.bn.weight"), "");
  EXPECT_EQ(nn::ReferenceNameSkipped("cnn.model.final.0.weight"), "");
  EXPECT_NE(nn::ReferenceNameSkipped("cnn.model.classifier.2.bias"), "");
}

}  // namespace
}  // namespace posevote
