// The cloud's colour rows scaled by a backbone's `color_scale` (common.h), shared by both backbones.
#pragma once

#include <ATen/ATen.h>

namespace posevote::backbones {

// rows: the cloud's (B×C×N) or a slice of it whose rows [first, first+3) are rgb. Returns `rows`
// itself for scale 1 (the reference's input, no copy), else a copy with those rows multiplied.
inline at::Tensor ScaleCloudColors(const at::Tensor& rows, int64_t first, double scale) {
  if (scale == 1.0) return rows;
  at::Tensor out = rows.clone();
  out.narrow(1, first, 3).mul_(scale);
  return out;
}

}  // namespace posevote::backbones
