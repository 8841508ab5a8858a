// A tiny synthetic training world (two objects, 128×96 frames, 256 points) for the trainer's
// tests (tests/train/train_test.cc, tests/distributed/distributed_test.cc).
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <torch/torch.h>

#include "posevote/nn/input.h"
#include "posevote/nn/sync_batch_norm.h"
#include "posevote/nn/trainer.h"
#include "posevote/synth/scene.h"

namespace posevote::nn {

inline synth::SyntheticSceneOptions SmallScene() {
  synth::SyntheticSceneOptions s;
  s.width = 128, s.height = 96;
  s.fx = s.fy = 1066.778 / 5, s.cx = 64, s.cy = 48;
  return s;
}

inline pipeline::PreprocessOptions SmallPreprocess() {
  pipeline::PreprocessOptions p;
  p.num_points = 256;
  p.num_threads = 1;
  p.pyramid.num_levels = 2;
  p.pyramid.num_neighbours = 8;
  return p;
}

// `frames` frames rendered with seeds first_seed, first_seed + 1, ...
inline TrainingSet SmallSet(int frames, int first_seed = 100) {
  pipeline::ObjectSet objects = synth::MakeSyntheticObjects(2).value();
  std::vector<pipeline::Frame> list;
  for (int i = 0; i < frames; ++i) {
    list.push_back(synth::RenderSyntheticFrame(objects, SmallScene(), first_seed + i).value());
  }
  return TrainingSet::FromFrames(std::move(list), std::move(objects));
}

// A small but real network: per-point 1×1 convolutions over the 9-channel cloud (xyz, rgb/255,
// normals) to the head outputs, with a BatchNorm between them unless `batch_norm` is false
// (synchronisable: train.sync_batchnorm, tests/distributed).
struct PointMlpImpl : torch::nn::Module {
  PointMlpImpl(int classes, int fields, bool batch_norm = true) : classes(classes), fields(fields) {
    // Without a bias before the BatchNorm (pt_utils' bn=True layers): its gradient would be 0 up
    // to rounding, which Adam scales up to full steps of noise.
    c1 = register_module("c1", torch::nn::Conv1d(torch::nn::Conv1dOptions(9, 32, 1).bias(!batch_norm)));
    if (batch_norm) bn = register_module("bn", SyncBatchNorm1d(32));
    c2 = register_module("c2", torch::nn::Conv1d(torch::nn::Conv1dOptions(32, classes + fields * 4, 1)));
  }
  VectorFieldHead::Output forward(const NetworkInput& in) {
    at::Tensor x = in.cloud.clone();
    x.narrow(1, 3, 3).div_(255.0);
    x = c1->forward(x);
    x = torch::relu(bn ? bn->forward(x) : x);
    x = c2->forward(x);
    const int64_t b = x.size(0), n = x.size(2);
    VectorFieldHead::Output out;
    out.seg_logits = x.narrow(1, 0, classes);
    out.offsets = x.narrow(1, classes, fields * 3).reshape({b, fields, 3, n}).permute({0, 1, 3, 2}) * 0.1;
    out.confidences = torch::sigmoid(x.narrow(1, classes + fields * 3, fields));
    return out;
  }
  int classes, fields;
  torch::nn::Conv1d c1{nullptr}, c2{nullptr};
  SyncBatchNorm1d bn{nullptr};
};
TORCH_MODULE(PointMlp);

// A torch module (holder) as the trainer's model, saved and loaded with torch::save / load; 8
// keypoints (9 fields).
template <typename Holder>
TrainableModel Trainable(Holder net,
                         std::function<util::Result<VectorFieldHead::Output>(const NetworkInput&)> forward,
                         int num_classes) {
  TrainableModel m;
  m.module = net.ptr();
  m.forward = std::move(forward);
  m.save = [net](const std::string& path) {
    torch::save(net, path);
    return util::Status::Ok();
  };
  m.load = [net](const std::string& path) mutable {
    torch::load(net, path);
    return util::Status::Ok();
  };
  m.num_keypoints = 8;
  m.num_classes = num_classes;
  return m;
}

}  // namespace posevote::nn
