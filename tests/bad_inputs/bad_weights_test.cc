// The weights-file part of the bad-input catalogue (bad_inputs_test.cc has the rest): checkpoints
// that are missing, empty, truncated, damaged, of another format, of another network config, or
// with tensors of the wrong shape or missing, each loaded by the real nn::Network (configs/
// dftr-tiny.yaml built from the build tree's backbone/fusion/head plugins) or by the real
// pipeline (predictor/learned with `predictor.params.weights`). Each case asserts the exact
// util::Status code and that the message names the file and, where there is one, the part
// (config key or tensor name). The one TU of the catalogue that includes torch.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <string>
#include <vector>

#include "posevote/nn/network.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/plugin/loader.h"
#include "../network/network_test_util.h"

namespace posevote {
namespace {

namespace fs = std::filesystem;
using util::StatusCode;

using nn_test::GetPlugins;

std::string TinyConfig() { return std::string(POSEVOTE_SOURCE_DIR) + "/configs/dftr-tiny.yaml"; }

std::optional<pipeline::LoadedConfig> LoadTiny(const std::vector<std::string>& overrides,
                                               util::Diagnostics& diagnostics) {
  return pipeline::LoadPipelineConfig(TinyConfig(), overrides, GetPlugins().loader, GetPlugins().registry, diagnostics);
}

// The network of configs/dftr-tiny.yaml (with `overrides`), randomly initialised with `seed`.
std::unique_ptr<nn::Network> TinyNetwork(const std::vector<std::string>& overrides = {}, std::uint64_t seed = 0) {
  util::Diagnostics diagnostics;
  auto loaded = LoadTiny(overrides, diagnostics);
  PV_CHECK_MSG(loaded.has_value(), diagnostics.ToString());
  auto config = nn::NetworkConfigFromParams(loaded->options.predictor.params);
  PV_CHECK_MSG(config.ok(), config.status().ToString());
  auto network = nn::Network::Create(*config, GetPlugins().registry, seed);
  PV_CHECK_MSG(network.ok(), network.status().ToString());
  return std::move(network).value();
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}
void WriteAll(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  PV_CHECK(out.good());
}

// A valid checkpoint of the tiny network (saved once per process), as bytes.
const std::string& GoodCheckpoint() {
  static const std::string* bytes = [] {
    const fs::path path = fs::temp_directory_path() / ("posevote_bad_weights_" + std::to_string(getpid()) + ".pt");
    const util::Status s = TinyNetwork({}, 1)->Save(path.string());
    PV_CHECK_MSG(s.ok(), s.ToString());
    auto* b = new std::string(ReadAll(path));
    fs::remove(path);
    return b;
  }();
  return *bytes;
}

// The checkpoint's pickled dict, edited by `edit`, pickled again (what a checkpoint written by
// another tool or an older posevote looks like).
std::string EditedCheckpoint(const std::function<void(c10::impl::GenericDict&)>& edit) {
  const std::string& good = GoodCheckpoint();
  c10::IValue value = torch::pickle_load(std::vector<char>(good.begin(), good.end()));
  c10::impl::GenericDict dict = value.toGenericDict();
  edit(dict);
  const std::vector<char> bytes = torch::pickle_save(c10::IValue(dict));
  return std::string(bytes.begin(), bytes.end());
}
c10::Dict<std::string, at::Tensor> Tensors(c10::impl::GenericDict& dict) {
  return c10::impl::toTypedDict<std::string, at::Tensor>(dict.at("tensors").toGenericDict());
}

// The checkpoint with `edit` applied to its first float tensor whose name starts with `prefix`
// (at least 2-dimensional when `matrix`).
std::optional<std::string> EditFirstTensor(
    const std::string& prefix, bool matrix,
    const std::function<void(c10::Dict<std::string, at::Tensor>&, const std::string&, const at::Tensor&)>& edit) {
  return EditedCheckpoint([&](c10::impl::GenericDict& d) {
    auto tensors = Tensors(d);
    for (const auto& entry : tensors) {
      if (entry.key().rfind(prefix, 0) == 0 && entry.value().is_floating_point() &&
          (!matrix || entry.value().dim() >= 2)) {
        const std::string key = entry.key();
        const at::Tensor value = entry.value();
        edit(tensors, key, value);
        return;
      }
    }
    PV_CHECK_MSG(false, "no tensor " << prefix << "*");
  });
}

struct WeightsCase {
  const char* name;
  StatusCode code;
  std::vector<std::string> names;  // besides the file's path, which every message must hold
  // The bytes of the weights file (nullopt: no file), and how it is loaded.
  std::function<std::optional<std::string>()> bytes;
  enum class Via { kNetworkLoad, kPipeline, kReferenceImport } via = Via::kNetworkLoad;
};

std::vector<WeightsCase> Cases() {
  using Via = WeightsCase::Via;
  const auto fixed = [](std::string b) { return [b]() -> std::optional<std::string> { return b; }; };
  return {
      {"missing_file", StatusCode::kNotFound, {"file not found"}, [] { return std::optional<std::string>(); }},
      {"empty_file", StatusCode::kParseError, {"not a file torch.save wrote"}, fixed("")},
      {"text_file",
       StatusCode::kParseError,
       {"not a file torch.save wrote", "expected a zip archive"},
       fixed("weights: this is not a checkpoint\n")},
      {"truncated_to_half",
       StatusCode::kParseError,
       {"damaged zip archive", "truncated"},
       [] { return std::optional<std::string>(GoodCheckpoint().substr(0, GoodCheckpoint().size() / 2)); }},
      {"truncated_by_one_byte",
       StatusCode::kParseError,
       {"damaged zip archive", "truncated"},
       [] { return std::optional<std::string>(GoodCheckpoint().substr(0, GoodCheckpoint().size() - 1)); }},
      {"damaged_data",
       StatusCode::kParseError,
       {},
       [] {
         std::string b = GoodCheckpoint();
         for (std::size_t i = 64; i < b.size() / 2; i += 7) b[i] = static_cast<char>(~b[i]);
         return std::optional<std::string>(b);
       }},
      {"not_a_posevote_checkpoint",
       StatusCode::kParseError,
       {"not a posevote checkpoint"},
       [] {
         return std::optional<std::string>(EditedCheckpoint([](c10::impl::GenericDict& d) { EXPECT_EQ(d.erase("format"), 1u); }));
       }},
      {"config_not_text",
       StatusCode::kParseError,
       {"malformed", "config"},
       [] {
         return std::optional<std::string>(
             EditedCheckpoint([](c10::impl::GenericDict& d) { d.insert_or_assign(std::string("config"), 5); }));
       }},
      {"other_network_config",
       StatusCode::kInvalidArgument,
       {"different network", "num_classes"},
       [] {
         return std::optional<std::string>(EditedCheckpoint([](c10::impl::GenericDict& d) {
           std::string text = d.at("config").toStringRef();
           const std::size_t at = text.find("num_classes: ");
           PV_CHECK(at != std::string::npos);
           text.insert(at + 13, "1");  // num_classes: 4 → 14
           d.insert_or_assign(std::string("config"), text);
         }));
       }},
      {"tensor_of_wrong_shape",
       StatusCode::kInvalidArgument,
       {"shape or type mismatch", "head."},
       [] {
         return EditFirstTensor("head.", true, [](auto& tensors, const std::string& key, const at::Tensor& value) {
           tensors.insert_or_assign(key, at::zeros({value.size(0) + 1, 1}));
         });
       }},
      {"tensor_of_wrong_type",
       StatusCode::kInvalidArgument,
       {"shape or type mismatch", "rgb_backbone."},
       [] {
         return EditFirstTensor("rgb_backbone.", false,
                                [](auto& tensors, const std::string& key, const at::Tensor& value) {
                                  tensors.insert_or_assign(key, value.to(at::kDouble));
                                });
       }},
      {"tensor_missing",
       StatusCode::kInvalidArgument,
       {"missing: ", "point_backbone."},
       [] {
         return EditFirstTensor("point_backbone.", false,
                                [](auto& tensors, const std::string& key, const at::Tensor&) { EXPECT_EQ(tensors.erase(key), 1u); });
       }},
      {"tensor_unexpected",
       StatusCode::kInvalidArgument,
       {"unexpected: ", "head.extra_weight"},
       [] {
         return std::optional<std::string>(EditedCheckpoint(
             [](c10::impl::GenericDict& d) { Tensors(d).insert(std::string("head.extra_weight"), at::ones({3})); }));
       }},
      {"tensors_not_tensors",
       StatusCode::kParseError,
       {"tensors", "is not a tensor"},
       [] {
         return std::optional<std::string>(EditedCheckpoint([](c10::impl::GenericDict& d) {
           c10::impl::GenericDict bad(c10::StringType::get(), c10::AnyType::get());
           bad.insert(std::string("head.weight"), std::string("0.5"));
           d.insert_or_assign(std::string("tensors"), bad);
         }));
       }},
      // The same files given to the pipeline: predictor/learned loads them at composition.
      {"pipeline_truncated_weights",
       StatusCode::kParseError,
       {"damaged zip archive", "truncated"},
       [] { return std::optional<std::string>(GoodCheckpoint().substr(0, 1000)); },
       Via::kPipeline},
      {"pipeline_weights_of_other_config",
       StatusCode::kInvalidArgument,
       {"different network"},
       [] {
         return std::optional<std::string>(EditedCheckpoint([](c10::impl::GenericDict& d) {
           std::string text = d.at("config").toStringRef();
           text.insert(text.find("num_classes: ") + 13, "1");
           d.insert_or_assign(std::string("config"), text);
         }));
       },
       Via::kPipeline},
      {"pipeline_missing_weights",
       StatusCode::kNotFound,
       {},
       [] { return std::optional<std::string>(); },
       Via::kPipeline},
      // A reference PyTorch state_dict: a posevote checkpoint is not one, and a dict of the wrong
      // tensors is refused by name.
      {"reference_import_of_text",
       StatusCode::kParseError,
       {"not a file torch.save wrote"},
       fixed("not a state dict"),
       Via::kReferenceImport},
  };
}

class WeightsCatalogue : public ::testing::TestWithParam<WeightsCase> {};

TEST_P(WeightsCatalogue, HasTheExactCategoryAndNamesTheFile) {
  const WeightsCase& c = GetParam();
  const fs::path path = fs::temp_directory_path() /
                        ("posevote_bad_weights_" + std::string(c.name) + "_" + std::to_string(getpid()) + ".pt");
  const std::optional<std::string> bytes = c.bytes();
  if (bytes) WriteAll(path, *bytes);
  util::Status status;
  switch (c.via) {
    case WeightsCase::Via::kNetworkLoad:
      status = TinyNetwork()->Load(path.string());
      break;
    case WeightsCase::Via::kReferenceImport: {
      auto report = TinyNetwork()->ImportReferenceStateDict(path.string());
      status = report.ok() ? util::Status::Ok() : report.status();
      break;
    }
    case WeightsCase::Via::kPipeline: {
      // The config loads; composing creates predictor/learned, which loads the weights: its
      // failure is an error diagnostic of the `predictor` section, marked in the config file,
      // with the loader's message (a diagnostic has no code: the code asserted below is the
      // one Network::Load gives for the same file).
      util::Diagnostics diagnostics;
      auto loaded = LoadTiny({"predictor.params.weights=" + path.string()}, diagnostics);
      ASSERT_TRUE(loaded.has_value()) << diagnostics.ToString();
      auto composed = pipeline::Pipeline::Compose(loaded->options, GetPlugins().registry, diagnostics);
      EXPECT_EQ(composed, nullptr);
      ASSERT_TRUE(diagnostics.has_errors());
      const util::Diagnostic& first = diagnostics.entries().front();
      EXPECT_EQ(first.severity, util::Severity::kError);
      EXPECT_EQ(first.path, "predictor") << diagnostics.ToString();
      EXPECT_EQ(first.mark.file, TinyConfig()) << diagnostics.ToString();
      EXPECT_NE(first.message.find(path.string()), std::string::npos) << diagnostics.ToString();
      for (const std::string& part : c.names) {
        EXPECT_NE(first.message.find(part), std::string::npos)
            << "should name '" << part << "': " << diagnostics.ToString();
      }
      status = TinyNetwork()->Load(path.string());
      break;
    }
  }
  fs::remove(path);
  EXPECT_EQ(status.code(), c.code) << status.ToString();
  EXPECT_NE(status.message().find(path.string()), std::string::npos)
      << "message should name the file: " << status.ToString();
  for (const std::string& part : c.names) {
    EXPECT_NE(status.message().find(part), std::string::npos)
        << "message should name '" << part << "': " << status.ToString();
  }
}

INSTANTIATE_TEST_SUITE_P(BadInputs, WeightsCatalogue, ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<WeightsCase>& param_info) {
                           return std::string(param_info.param.name);
                         });

}  // namespace
}  // namespace posevote
