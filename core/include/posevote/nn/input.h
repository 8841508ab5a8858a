// Building the network's input batch (nn::NetworkInput, the reference loader's dict, docs/references.md §1.1)
// from preprocessed frames.
//
// Layout (B observations, all of the same size; N sampled points; level l of the pyramid has N_l
// points, N_0 = N; k neighbours per level):
//   rgb        B×3×H×W float32, RGB order, 0–255, no normalisation (docs/references.md §6 item 1)
//   cloud      B×9×N   float32: x, y, z (m, camera frame), r, g, b (0–255), nx, ny, nz
//   choose     B×N     int64: flat pixel index row·W + column of each point
//   xyz[l]     B×N_l×3 float32: the first N_l sampled points
//   neighbours[l] B×N_l×k int64, pool[l] B×N_{l+1}×k int64, interp[l] B×N_l×1 int64
//              (geometry::PointPyramid::Level: neighbours, pool, upsample)
//   [FFB6D] fusion indices, only when the pyramid has them (docs/references.md §3.7), one entry per stage in
//   the pyramid's order (ds0…ds{L−1}, then up0…):
//     r2p_ds[l] / r2p_up[j]  B×P×k_f int64: nearest pixels of each stage point (point_to_pixels)
//     p2r_ds[l] / p2r_up[j]  B×(rows·cols)×1 int64: nearest stage point of each strided pixel
// Tensors are on the CPU, contiguous, and own their memory (nothing aliases the Observation).
// Thread-safety: reentrant. Cost: one pass over the pixels and the index rows, plus the range
// checks of every index (about 0.3 M indices for 12 800 points).
#pragma once

#include <opencv2/core/mat.hpp>
#include <vector>

#include "posevote/nn/interfaces.h"
#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::nn {

// One batch from `observations` and the RGB image of each one's frame (rgb[b] belongs to
// observations[b]: CV_8UC3, RGB order, observation.height × observation.width, as
// pipeline::Frame::rgb). Errors (kInvalidArgument, naming the observation and the field): no
// observation, a missing or null entry, image count, type or size mismatch, points without
// colours, normals (preprocess `normals: none`) or pixel indices of the same count, a pixel index
// outside the image, a missing point pyramid (preprocess `pyramid: {levels: 0}`), a pyramid that
// does not describe the observation's points (level sizes, index ranges), and observations of
// different sizes (points, image, levels, neighbours, fusion stages) in one batch.
util::Result<NetworkInput> BuildNetworkInput(const std::vector<const pipeline::Observation*>& observations,
                                             const std::vector<cv::Mat>& rgb);
// A batch of one.
util::Result<NetworkInput> BuildNetworkInput(const pipeline::Observation& observation, const cv::Mat& rgb);

// A copy of every tensor of `input` on `device` (for example CUDA when torch has it).
NetworkInput NetworkInputTo(const NetworkInput& input, const at::Device& device);

}  // namespace posevote::nn
