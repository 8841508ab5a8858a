// weights inspect (torch-free) and weights import (torch builds): what a torch.save file holds,
// and a reference checkpoint converted once into a posevote checkpoint (docs/network.md).
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "cli_util.h"
#include "commands.h"
#include "posevote/io/torch_file.h"
#include "torch_commands.h"

namespace posevote::apps {

namespace {

struct WeightsArgs {
  std::string file;
  int max_items = 50;
  WeightsImportArgs import;  // run by libposevote_cli_torch.so (torch_commands.h)
};

// The tree as torch.load would show it, one value a line; the top level and the state_dict are
// listed whole, other containers up to `max_items` entries (0: all).
void PrintTree(const io::TorchFile& file, const io::PickleValue* v, const std::string& label, int depth,
               const io::PickleValue* state_dict, int max_items, std::ostream& os) {
  os << std::string(static_cast<std::size_t>(2 * depth), ' ') << label << ": " << v->Describe(file) << "\n";
  const bool whole = v == state_dict || depth == 0 || max_items <= 0;
  const std::size_t limit = whole ? std::size_t(-1) : static_cast<std::size_t>(max_items);
  std::size_t shown = 0, total = 0;
  if (v->kind == io::PickleValue::Kind::kDict || v->kind == io::PickleValue::Kind::kObject) {
    total += v->entries.size();
    for (const auto& [k, value] : v->entries) {
      if (shown++ >= limit) break;
      const std::string key = k->is_string() ? "'" + k->text + "'" : k->Describe(file);
      PrintTree(file, value, key, depth + 1, state_dict, max_items, os);
    }
  }
  if (v->kind == io::PickleValue::Kind::kList || v->kind == io::PickleValue::Kind::kTuple ||
      v->kind == io::PickleValue::Kind::kSet) {
    total += v->items.size();
    for (std::size_t i = 0; i < v->items.size(); ++i) {
      if (shown++ >= limit) break;
      PrintTree(file, v->items[i], "[" + std::to_string(i) + "]", depth + 1, state_dict, max_items, os);
    }
  }
  if (total > limit) {
    os << std::string(static_cast<std::size_t>(2 * depth + 2), ' ') << "… " << (total - limit)
       << " more (--max-items 0 shows all)\n";
  }
}

int RunInspect(const WeightsArgs& args) {
  auto file = io::ReadTorchFile(args.file);
  if (!file.ok()) {
    std::cerr << "error: " << file.status().message() << "\n";
    return kExitFailure;
  }
  const io::TorchFile& f = **file;
  std::uint64_t bytes = 0;
  for (const io::TorchStorage& s : f.storages) bytes += s.nbytes;
  std::cout << args.file << ": torch.save " << f.format << " format, pickle protocol " << f.protocol
            << (f.big_endian ? ", big-endian" : "") << "; " << f.tensors.size() << " tensors in " << f.storages.size()
            << " storages (" << bytes << " bytes)\n";
  auto view = io::FindStateDict(f);
  const io::PickleValue* state_dict = nullptr;
  if (view.ok()) {
    std::int64_t elements = 0;
    for (const auto& [name, t] : view->tensors) elements += t->numel();
    state_dict = view->where.empty() ? f.root : f.root->Find(view->where);
    std::cout << "state_dict: " << (view->where.empty() ? "the top level" : "'" + view->where + "'") << ", "
              << view->tensors.size() << " tensors, " << elements << " elements\n";
  } else if (const io::PickleValue* format = f.root->Find("format"); format && format->is_string() &&
                                                                      format->text.starts_with("posevote-checkpoint")) {
    std::cout << "a posevote checkpoint (" << format->text << "): its network config and tensors\n";
  } else {
    std::cout << "state_dict: none found\n";
  }
  PrintTree(f, f.root, "(top)", 0, state_dict, args.max_items, std::cout);
  return kExitOk;
}

}  // namespace

void AddWeightsCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<WeightsArgs>();
  CLI::App* weights = app.add_subcommand("weights", "inspect torch.save checkpoints, import reference ones");
  weights->require_subcommand(1);
  CLI::App* inspect = weights->add_subcommand(
      "inspect", "list what a checkpoint holds (format, keys, shapes, dtypes, other entries), reading no code");
  inspect->add_option("file", args->file, "a file torch.save or posevote wrote")->required()->check(CLI::ExistingFile);
  inspect->add_option("--max-items", args->max_items,
                      "entries shown per nested container other than the state_dict (0: all)")
      ->check(CLI::NonNegativeNumber);
  inspect->callback([args, exit_code] { *exit_code = RunInspect(*args); });
#ifdef POSEVOTE_WITH_TORCH
  CLI::App* import = weights->add_subcommand(
      "import", "convert a DFTr / FFB6D / PVN3D checkpoint into a posevote checkpoint for a config's network");
  import->add_option("--config", args->import.config, "pipeline config whose predictor/learned network receives it")->required();
  import->add_option("--reference", args->import.reference, "the reference checkpoint (torch.save: training checkpoint or state_dict)")
      ->required();
  import->add_option("--out", args->import.out, "the posevote checkpoint to write")->required();
  import->add_option("--set", args->import.overrides, "override a config value (repeatable)")->take_all();
  import->add_flag("--allow-partial", args->import.allow_partial, "write even when tensors are missing or unmatched (exit 0)");
  import->add_flag("--verbose", args->import.verbose, "list every tensor loaded");
  import->callback([args, exit_code] {
    const TorchCommands* torch = TorchCommandsOrReport("weights import");
    *exit_code = torch == nullptr ? kExitUsage : torch->weights_import(args->import);
  });
#endif
}

}  // namespace posevote::apps
