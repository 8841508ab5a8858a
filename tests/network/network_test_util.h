// Shared by the torch tests that build networks from the shipped configs on the build tree's
// real plugin libraries (network_test, ffb6d_pvn3d_network_test, bad_weights_test): one loader and
// registry per test binary, config loading, network creation, and a seeded synthetic sample at a
// config's input size.
#pragma once

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "posevote/nn/input.h"
#include "posevote/nn/network.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/synth/scene.h"
#include "posevote/plugin/loader.h"

namespace posevote::nn_test {

// One loader and registry for the whole binary (a second loader would register every library
// again and fail on duplicate keys); also nn::ComponentRegistry().
struct Plugins {
  plugin::Loader loader;
  plugin::Registry registry;
};
inline Plugins& GetPlugins() {
  static Plugins* p = [] {
    auto* plugins = new Plugins();
    const util::Status s = plugins->loader.LoadFolders({POSEVOTE_BUILD_PLUGIN_DIR}, plugins->registry);
    EXPECT_TRUE(s.ok()) << s.message();
    nn::SetComponentRegistry(&plugins->registry);
    return plugins;
  }();
  return *p;
}

inline std::string ConfigPath(const std::string& name) { return std::string(POSEVOTE_SOURCE_DIR) + "/configs/" + name; }

inline pipeline::LoadedConfig LoadConfig(const std::string& name, const std::vector<std::string>& overrides = {}) {
  util::Diagnostics diagnostics;
  auto loaded = pipeline::LoadPipelineConfig(ConfigPath(name), overrides, GetPlugins().loader, GetPlugins().registry,
                                             diagnostics);
  EXPECT_TRUE(loaded.has_value()) << name << ": " << diagnostics.ToString();
  return loaded.value_or(pipeline::LoadedConfig{});
}

inline nn::NetworkConfig NetConfig(const std::string& name, const std::vector<std::string>& overrides = {}) {
  auto c = nn::NetworkConfigFromParams(LoadConfig(name, overrides).options.predictor.params);
  EXPECT_TRUE(c.ok()) << c.status().message();
  return c.ok() ? *c : nn::NetworkConfig{};
}

inline std::unique_ptr<nn::Network> MakeNet(const nn::NetworkConfig& c, std::uint64_t seed = 0) {
  auto net = nn::Network::Create(c, GetPlugins().registry, seed);
  EXPECT_TRUE(net.ok()) << net.status().message();
  return net.ok() ? std::move(net).value() : nullptr;
}

// A seeded synthetic frame at the config's size, preprocessed by the config's own pipeline.
struct Sample {
  bool ok = false;  // false when any step failed (a gtest failure says which)
  pipeline::ObjectSet objects;
  pipeline::Frame frame;
  pipeline::Observation observation;
  nn::NetworkInput input;
};
// Fills `s` (s.ok on success); every failure is a fatal gtest failure naming the step.
inline void MakeSample(const std::string& config_name, std::uint64_t seed, Sample& s) {
  const pipeline::LoadedConfig loaded = LoadConfig(config_name);
  auto c = nn::NetworkConfigFromParams(loaded.options.predictor.params);
  ASSERT_TRUE(c.ok()) << c.status().message();
  // One object per non-background class (class c is object id c), at most the 6 built-in ones.
  auto objects = synth::MakeSyntheticObjects(std::min(c->num_classes - 1, 6));
  ASSERT_TRUE(objects.ok()) << objects.status().message();
  s.objects = std::move(objects).value();
  auto frame = synth::RenderSyntheticFrame(s.objects, synth::SceneOptionsForImage(c->image_width, c->image_height),
                                              seed);
  ASSERT_TRUE(frame.ok()) << frame.status().message();
  s.frame = std::move(frame).value();
  // The config's preprocessing, composed with the oracle (so that no network is built here).
  pipeline::PipelineOptions preprocess_only = loaded.options;
  preprocess_only.predictor = {"predictor/oracle", config::ConfigNode::Map(), {}, {}};
  util::Diagnostics diagnostics;
  auto composed = pipeline::Pipeline::Compose(preprocess_only, GetPlugins().registry, diagnostics);
  ASSERT_NE(composed, nullptr) << diagnostics.ToString();
  auto observation = composed->Preprocess(s.frame);
  ASSERT_TRUE(observation.ok()) << observation.status().message();
  s.observation = std::move(observation).value();
  auto input = nn::BuildNetworkInput(s.observation, s.frame.rgb);
  ASSERT_TRUE(input.ok()) << input.status().message();
  s.input = std::move(input).value();
  s.ok = true;
}

inline bool SameTensors(const std::map<std::string, at::Tensor>& a, const std::map<std::string, at::Tensor>& b) {
  if (a.size() != b.size()) return false;
  for (const auto& [name, t] : a) {
    auto it = b.find(name);
    if (it == b.end() || !at::equal(t, it->second)) return false;
  }
  return true;
}

}  // namespace posevote::nn_test
