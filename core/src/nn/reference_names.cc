// The reference (DFTr / FFB6D / PVN3D) state_dict names → ours (docs/network.md has the table).
//
// One reference name can mean two of our tensors: DFTr's FFB6D.__init__ reuses FFB6D's list names
// (ds_fuse_r2p_pre_layers.0 is the DFTr wrapper's rgb_pre at ds3; in FFB6D it is the r2p_pre of
// the fusion module at ds0). ReferenceNameMap gives the DFTr meaning (the table below);
// ReferenceNameCandidates gives every meaning, and the import takes the one the network has.
//
// Our names are <role>.<component's own names>; the components name their modules after the
// reference's own submodules (PSPNet: feats.*, psp.*, up_1.*, final.*; RandLA-Net: fc0.*,
// dilated_res_blocks.*, decoder_blocks.*; DFTr.py inside the block; DenseFusion's conv2_rgb, ...),
// so a rule maps the reference *prefix* that the FFB6D-style composition introduced
// (cnn_ds_stages.2.1 = layer4, ds_dftr_layer.0 = the block at ds3, ...) and keeps the rest.
//
// Batch norms inside conv wrappers: the pt_utils Conv1d/Conv2d of DFTr's and FFB6D's
// models/pytorch_utils.py and of PVN3D's etw_pytorch_utils add their BatchNorm wrapper as
// `normlayer` (`<conv>.normlayer.bn.*`); RandLA-Net's own pytorch_utils adds it as `bn`
// (`<conv>.bn.bn.*`, kept as is: our randla modules hold the same wrapper). Our ConvBnRelu modules
// (fusion blocks, PointNet++ layers) have the batch norm as `bn.*`, so the rules marked kUnwrapBn /
// kUnwrapAllBn turn either wrapper into `bn.`; the heads' pt_utils.Seq layers become flat
// Sequential indices (kSeq).
//
// Tensors of modules that a reference builds but whose forward never uses them (PVN3D's ResNet
// `fc`, Modified_PSPNet's `final_seg` and `classifier`) have no counterpart: ReferenceNameSkipped
// names them and says why, and the import lists them as skipped.
#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "posevote/nn/network.h"

namespace posevote::nn {

namespace {

enum class Inner {
  kKeep,         // the rest of the name is the same on both sides
  kUnwrapBn,     // a pt_utils Conv (conv + BatchNorm wrapper): "normlayer.bn.x" / "bn.bn.x" → "bn.x"
  kUnwrapAllBn,  // pt_utils wrappers anywhere in the rest (PointNet++'s SharedMLP layers):
                 // every "normlayer.bn." / "bn.bn." segment → "bn."
  kSeq,          // a pt_utils.Seq of Conv1d wrappers: "i.conv.x" → "3i.x", "i.normlayer.bn.x" → "3i+1.x"
                 // (our heads are flat Sequentials of Conv1d, BatchNorm1d, ReLU triples)
};

struct Rule {
  std::string_view from;  // reference prefix (with the trailing '.')
  std::string_view to;    // our prefix
  Inner inner;
};
constexpr Inner kKeep = Inner::kKeep;
constexpr Inner kUnwrapBn = Inner::kUnwrapBn;
constexpr Inner kUnwrapAllBn = Inner::kUnwrapAllBn;
constexpr Inner kSeq = Inner::kSeq;

// Longest match wins; listed longest-first within each family for readability.
constexpr std::array kRules = {
    // ---- image branch: FFB6D/DFTr's FFB6D.__init__ regrouping of PSPNet (ffb6d_linemod.py) ----
    Rule{"cnn_pre_stages.0.", "rgb_backbone.feats.conv1.", kKeep},
    Rule{"cnn_pre_stages.1.", "rgb_backbone.feats.bn1.", kKeep},
    Rule{"cnn_ds_stages.0.", "rgb_backbone.feats.layer1.", kKeep},
    Rule{"cnn_ds_stages.1.", "rgb_backbone.feats.layer2.", kKeep},
    Rule{"cnn_ds_stages.2.0.", "rgb_backbone.feats.layer3.", kKeep},
    Rule{"cnn_ds_stages.2.1.", "rgb_backbone.feats.layer4.", kKeep},
    Rule{"cnn_ds_stages.3.0.", "rgb_backbone.psp.", kKeep},
    Rule{"cnn_up_stages.0.0.", "rgb_backbone.up_1.", kKeep},
    Rule{"cnn_up_stages.1.0.", "rgb_backbone.up_2.", kKeep},
    Rule{"cnn_up_stages.2.0.", "rgb_backbone.final.", kKeep},
    Rule{"cnn_up_stages.3.0.", "rgb_backbone.up_3.", kKeep},
    Rule{"cnn_up_stages.3.1.", "rgb_backbone.final.", kKeep},  // `final` again: the shared module
    // PVN3D's ModifiedResnet keeps the PSPNet whole as cnn.model. (its final.0 is the 64→128 conv of
    // backbone/resnet34_psp `final: pvn3d`; KpOF_layer's 256-wide layer is head `kp_widths`, kSeq as the rest).
    Rule{"cnn.model.", "rgb_backbone.", kKeep},
    // ---- point branch: RandLA-Net regrouped (rndla_*_stages) or whole (rndla.*) ----
    Rule{"rndla_pre_stages.", "point_backbone.fc0.", kKeep},
    Rule{"rndla_ds_stages.", "point_backbone.dilated_res_blocks.", kKeep},
    Rule{"rndla_up_stages.", "point_backbone.decoder_blocks.", kKeep},
    Rule{"rndla.", "point_backbone.", kKeep},
    // PVN3D's PointNet++ (pvn3d.py: self.pointnet2 = Pointnet2MSG): SA_modules / FP_modules as ours.
    Rule{"pointnet2.", "point_backbone.", kUnwrapAllBn},
    // ---- DFTr blocks: the only used list entries are ds index 3 and up index 0 (docs/references.md §1.3) ----
    Rule{"ds_fuse_r2p_pre_layers.0.", "fusion.ds3.rgb_pre.", kUnwrapBn},
    Rule{"ds_fuse_p2r_pre_layers.0.", "fusion.ds3.point_pre.", kUnwrapBn},
    Rule{"ds_dftr_layer.0.", "fusion.ds3.dftr.", kKeep},
    Rule{"ds_fuse_r2p_fuse_layers.0.", "fusion.ds3.rgb_post.", kUnwrapBn},
    Rule{"ds_fuse_p2r_fuse_layers.0.", "fusion.ds3.point_post.", kUnwrapBn},
    Rule{"up_fuse_r2p_pre_layers.0.", "fusion.up0.rgb_pre.", kUnwrapBn},
    Rule{"up_fuse_p2r_pre_layers.0.", "fusion.up0.point_pre.", kUnwrapBn},
    Rule{"up_dftr_layer.0.", "fusion.up0.dftr.", kKeep},
    Rule{"up_fuse_r2p_fuse_layers.0.", "fusion.up0.rgb_post.", kUnwrapBn},
    Rule{"up_fuse_p2r_fuse_layers.0.", "fusion.up0.point_post.", kUnwrapBn},
    // ---- final fusion and heads ----
    Rule{"final_fusion_layer.", "final_fusion.", kKeep},
    Rule{"rgbd_seg_layer.", "head.rgbd_seg_layer.", kSeq},
    Rule{"kp_ofst_layer.", "head.kp_ofst_layer.", kSeq},
    Rule{"ctr_ofst_layer.", "head.ctr_ofst_layer.", kSeq},
    Rule{"kp_ofst_score_layer.", "head.kp_ofst_score_layer.", kSeq},
    Rule{"ctr_ofst_score_layer.", "head.ctr_ofst_score_layer.", kSeq},
    // PVN3D (pvn3d.py): DenseFusion as rgbd_feat, the heads as SEG_layer / KpOF_layer / CtrOf_layer.
    Rule{"rgbd_feat.", "final_fusion.", kKeep},
    Rule{"SEG_layer.", "head.rgbd_seg_layer.", kSeq},
    Rule{"KpOF_layer.", "head.kp_ofst_layer.", kSeq},
    // The spelling of posevote's rules before issue 15 (tests/ffb6d_pvn3d writes it); no
    // reference state_dict has it.
    Rule{"CtrOf_layer.", "head.ctr_ofst_layer.", kSeq},
};

// The reference's names of a conv wrapper's batch norm (file comment), each → "bn.".
constexpr std::array<std::string_view, 2> kBnWrappers = {"normlayer.bn.", "bn.bn."};

// "normlayer.bn.x" / "bn.bn.x" → "bn.x"; false (unchanged) when `rest` starts with neither.
bool UnwrapLeadingBn(std::string& rest) {
  for (std::string_view wrapper : kBnWrappers) {
    if (rest.starts_with(wrapper)) {
      rest.replace(0, wrapper.size(), "bn.");
      return true;
    }
  }
  return false;
}

// The same at every segment: "mlps.0.layer2.normlayer.bn.x" → "mlps.0.layer2.bn.x".
void UnwrapEveryBn(std::string& rest) {
  for (std::size_t at = 0;;) {
    for (std::string_view wrapper : kBnWrappers) {
      if (std::string_view(rest).substr(at).starts_with(wrapper)) {
        rest.replace(at, wrapper.size(), "bn.");
        break;
      }
    }
    const std::size_t dot = rest.find('.', at);
    if (dot == std::string::npos) return;
    at = dot + 1;
  }
}

// Modules a reference builds (so its state_dict holds them) but whose output no result of its
// forward depends on; the reasons cite the reference code (docs/network.md, "Skipped modules").
struct Skipped {
  std::string_view from;  // reference prefix (with the trailing '.')
  std::string_view reason;
};
constexpr std::array kSkipped = {
    Skipped{"cnn.model.feats.fc.",
            "PVN3D: the ResNet-34's ImageNet classifier, never called (lib/extractors.py ResNet.forward returns "
            "layer4's features; its self.fc call is commented out)"},
    Skipped{"cnn.model.final_seg.",
            "PVN3D: Modified_PSPNet's segmentation map, computed but dropped by PVN3D.forward (rgb_seg is unused)"},
    Skipped{"cnn.model.classifier.",
            "PVN3D: Modified_PSPNet's classifier, never called (lib/pspnet.py Modified_PSPNet.forward)"},
};

// FFB6D's fusion modules (ffb6d.py): {ds,up}_fuse_{r2p,p2r}_{pre,fuse}_layers.<i>.rest →
// fusion.{ds,up}<i>.{r2p,p2r}_{pre,fuse}.rest with the pt_utils "normlayer.bn." → "bn."; "" otherwise.
std::string Ffb6dFusionName(const std::string& name) {
  for (const char* part : {"ds", "up"}) {
    for (const char* direction : {"r2p", "p2r"}) {
      for (const char* layer : {"pre", "fuse"}) {
        const std::string from = std::string(part) + "_fuse_" + direction + "_" + layer + "_layers.";
        if (!name.starts_with(from)) continue;
        const std::size_t dot = name.find('.', from.size());
        if (dot == std::string::npos || dot == from.size() || dot - from.size() > 2) return "";
        const std::string index = name.substr(from.size(), dot - from.size());
        if (index.find_first_not_of("0123456789") != std::string::npos) return "";
        std::string rest = name.substr(dot + 1);
        UnwrapLeadingBn(rest);
        if (rest.empty()) return "";
        return "fusion." + std::string(part) + index + "." + direction + "_" + layer + "." + rest;
      }
    }
  }
  return "";
}

}  // namespace

std::string ReferenceNameMap(const std::string& reference_name) {
  const Rule* best = nullptr;
  for (const Rule& rule : kRules) {
    if (reference_name.starts_with(rule.from) && (best == nullptr || rule.from.size() > best->from.size())) {
      best = &rule;
    }
  }
  if (best == nullptr) return "";
  std::string rest = reference_name.substr(best->from.size());
  if (best->inner == Inner::kUnwrapBn) UnwrapLeadingBn(rest);
  if (best->inner == Inner::kUnwrapAllBn) UnwrapEveryBn(rest);
  if (best->inner == Inner::kSeq) {
    const std::size_t dot = rest.find('.');
    if (dot == std::string::npos || dot == 0) return "";
    int layer = 0;
    for (std::size_t i = 0; i < dot; ++i) {
      if (rest[i] < '0' || rest[i] > '9') return "";
      layer = layer * 10 + (rest[i] - '0');
    }
    std::string inner = rest.substr(dot + 1);
    if (inner.starts_with("conv.")) {
      rest = std::to_string(3 * layer) + inner.substr(4);
    } else if (UnwrapLeadingBn(inner)) {
      rest = std::to_string(3 * layer + 1) + inner.substr(2);
    } else {
      return "";
    }
  }
  if (rest.empty()) return "";
  return std::string(best->to) + rest;
}

std::vector<std::string> ReferenceNameCandidates(const std::string& reference_name) {
  std::vector<std::string> out;
  if (std::string dftr = ReferenceNameMap(reference_name); !dftr.empty()) out.push_back(std::move(dftr));
  if (std::string ffb6d = Ffb6dFusionName(reference_name); !ffb6d.empty() && (out.empty() || out[0] != ffb6d)) {
    out.push_back(std::move(ffb6d));
  }
  return out;
}

std::string ReferenceNameSkipped(const std::string& reference_name) {
  for (const Skipped& skipped : kSkipped) {
    if (reference_name.starts_with(skipped.from)) return std::string(skipped.reason);
  }
  return "";
}

}  // namespace posevote::nn
