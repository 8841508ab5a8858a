// The training loss of DFTr as its released code computes it (docs/references.md §2.4;
// DFTr models/loss.py::of_l1_loss, FFB6D models/loss.py::FocalLoss):
//
//   total = seg_weight·Focal + kp_weight·L_kp + ctr_weight·L_ctr
//
//   Focal = mean over the B·N points of −(1 − p_t)^γ · log p_t, p_t = softmax(logits)[label];
//           (1 − p_t)^γ is a constant for the gradient (the reference multiplies by
//           Variable(logpt.data.exp()), which is detached).
//   For a field f (keypoint or center) and a batch item b, over its foreground points F_b
//   (label > 0, any class), with c clamped to [1e-7, 1 − 1e-7]:
//     L_{b,f} = Σ_{i∈F_b} Σ_{d∈xyz} ( c_{f,i}·|o_{f,i,d} − o*_{f,i,d}| − w·log c_{f,i} ) / (|F_b| + 1e-3)
//   L_kp = Σ_b Σ_{f<K} L_{b,f} (summed, not averaged, as the reference's .sum()), L_ctr = Σ_b L_{b,K}.
//   A head without confidences (head/keypoint_offsets `confidence: false`, as FFB6D and PVN3D have)
//   gives an undefined confidences tensor: then c = 1 and there is no log term, which is FFB6D's
//   and PVN3D's own of_l1_loss (Σ_i Σ_d |o − o*| / (|F_b| + 1e-3)).
//
// Shapes (VectorFieldHead::Output): seg_logits B×C×N, offsets B×(K+1)×N×3, confidences
// B×(K+1)×N; targets: labels B×N int64 (class index, 0 = background), offsets B×(K+1)×N×3 (m).
// Thread-safety: pure functions of their tensors.
#pragma once

#include <ATen/core/Tensor.h>

#include "posevote/nn/interfaces.h"
#include "posevote/pipeline/config.h"

namespace posevote::nn {

struct LossTargets {
  at::Tensor labels;   // B×N int64
  at::Tensor offsets;  // B×(K+1)×N×3 float
};

struct LossTerms {
  at::Tensor total;  // scalar, the weighted sum
  at::Tensor seg;    // scalar, unweighted focal loss
  at::Tensor kp;     // scalar, unweighted L_kp
  at::Tensor ctr;    // scalar, unweighted L_ctr
};

// Focal loss over B×C×N logits and B×N labels (mean over points).
at::Tensor FocalLoss(const at::Tensor& logits, const at::Tensor& labels, double gamma);

// Per batch item and field, L_{b,f} above: returns B×F. `confidences` may be undefined (c = 1).
at::Tensor ConfidenceOffsetLoss(const at::Tensor& offsets, const at::Tensor& confidences,
                                const at::Tensor& target_offsets, const at::Tensor& labels, double log_weight);

// The whole loss. PV_CHECKs the shapes (a programmer error, not user input).
LossTerms ComputeLoss(const VectorFieldHead::Output& output, const LossTargets& targets,
                      const pipeline::LossOptions& options);

}  // namespace posevote::nn
