#include "posevote/nn/loss.h"

#include <torch/torch.h>

#include "posevote/util/check.h"

namespace posevote::nn {

at::Tensor FocalLoss(const at::Tensor& logits, const at::Tensor& labels, double gamma) {
  PV_CHECK_MSG(logits.dim() == 3 && labels.dim() == 2 && logits.size(0) == labels.size(0) &&
                   logits.size(2) == labels.size(1),
               "FocalLoss: logits B×C×N and labels B×N expected");
  // B×C×N → (B·N)×C, as the reference's view/transpose.
  const at::Tensor flat = logits.transpose(1, 2).reshape({-1, logits.size(1)});
  const at::Tensor logpt = torch::log_softmax(flat, 1).gather(1, labels.reshape({-1, 1}).to(torch::kLong)).reshape(-1);
  const at::Tensor pt = logpt.detach().exp();
  return (-torch::pow(1.0 - pt, gamma) * logpt).mean();
}

at::Tensor ConfidenceOffsetLoss(const at::Tensor& offsets, const at::Tensor& confidences,
                                const at::Tensor& target_offsets, const at::Tensor& labels, double log_weight) {
  PV_CHECK_MSG(offsets.dim() == 4 && offsets.size(3) == 3 && offsets.sizes() == target_offsets.sizes() &&
                   (!confidences.defined() ||
                    (confidences.dim() == 3 && confidences.size(0) == offsets.size(0) &&
                     confidences.size(1) == offsets.size(1) && confidences.size(2) == offsets.size(2))) &&
                   labels.dim() == 2 && labels.size(0) == offsets.size(0) && labels.size(1) == offsets.size(2),
               "ConfidenceOffsetLoss: offsets B×F×N×3, confidences B×F×N (or none), labels B×N expected");
  const at::Tensor w = (labels > 0).to(offsets.scalar_type()).unsqueeze(1).unsqueeze(3);  // B×1×N×1
  at::Tensor per_coord = (offsets - target_offsets).abs();                                // B×F×N×3
  if (confidences.defined()) {
    const at::Tensor c = confidences.clamp(1e-7, 1.0 - 1e-7).unsqueeze(3);  // B×F×N×1
    per_coord = c * per_coord - log_weight * torch::log(c);
  }
  const at::Tensor summed = (w * per_coord).sum({2, 3});                                  // B×F
  const at::Tensor count = w.sum({2, 3});                                                 // B×1
  return summed / (count + 1e-3);
}

LossTerms ComputeLoss(const VectorFieldHead::Output& output, const LossTargets& targets,
                      const pipeline::LossOptions& options) {
  PV_CHECK_MSG(output.offsets.dim() == 4 && output.offsets.size(1) >= 1, "ComputeLoss: offsets B×(K+1)×N×3 expected");
  LossTerms t;
  t.seg = FocalLoss(output.seg_logits, targets.labels, options.focal_gamma);
  const at::Tensor per_field =
      ConfidenceOffsetLoss(output.offsets, output.confidences, targets.offsets, targets.labels, options.log_weight);
  const int64_t k = per_field.size(1) - 1;
  t.kp = k > 0 ? per_field.narrow(1, 0, k).sum() : torch::zeros({}, per_field.options());
  t.ctr = per_field.narrow(1, k, 1).sum();
  t.total = options.seg_weight * t.seg + options.kp_weight * t.kp + options.ctr_weight * t.ctr;
  return t;
}

}  // namespace posevote::nn
