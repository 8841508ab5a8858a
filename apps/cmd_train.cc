// train's command line: its options here (help and argument errors need no torch), the run in
// libposevote_cli_torch.so (torch_train.cc), opened when the command runs (torch_commands.h).
#include "cli_util.h"
#include "commands.h"
#include "torch_commands.h"

namespace posevote::apps {

void AddDistributedOptions(CLI::App* cmd, nn::DistributedFlags* flags) {
  cmd->add_option("--dist-url", flags->url,
                  "join a process group: tcp://HOST:PORT of rank 0 (or env://: MASTER_ADDR, MASTER_PORT); without it "
                  "the torchrun environment (WORLD_SIZE, RANK, ...) when set");
  cmd->add_option("--world-size", flags->world_size, "processes in the group (default WORLD_SIZE)")
      ->check(CLI::Range(1, 1 << 20));
  cmd->add_option("--rank", flags->rank, "this process's rank, 0..N-1 (default RANK)")->check(CLI::Range(0, 1 << 20));
  cmd->add_option("--dist-backend", flags->backend, "auto | gloo | nccl (auto: gloo on CPU)")->capture_default_str();
  cmd->add_option("--dist-timeout", flags->timeout_s,
                  "seconds any rank waits for the others in a collective or at the rendezvous")
      ->capture_default_str();
}

void AddTrainCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<TrainArgs>();
  CLI::App* cmd = app.add_subcommand("train", "train a config's predictor/learned network on a BOP dataset's train split");
  cmd->add_option("--config", args->config, "pipeline config with predictor/learned and a train: section")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--dataset", args->dataset, "BOP-format dataset root")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--split", args->split, "split folder to train on")->capture_default_str();
  cmd->add_option("--out", args->out, "output folder: checkpoints, logs, loss curves")->required();
  cmd->add_option("--epochs", args->epochs, "epochs in total (overrides train.epochs)")->check(CLI::Range(1, 100000));
  cmd->add_flag("--resume", args->resume, "continue the run in --out from its last checkpoint");
  cmd->add_flag("--profile", args->profile,
                "after each epoch, print steps/s and the share of the step time spent waiting for data, in the "
                "forward pass and loss, the backward pass, the optimiser and logging");
  cmd->add_option("--recalibrate-bn", args->recalibrate_bn,
                  "no training: recompute these weights' BatchNorm statistics over the training split "
                  "(train.bn_recalibration_batches batches), write OUT/recalibrated.pt and validate it")
      ->check(CLI::ExistingFile)
      ->excludes("--resume");
  cmd->add_option("--set", args->overrides, "override a config value (repeatable)")->take_all();
  AddDistributedOptions(cmd, &args->dist);
  cmd->callback([args, exit_code] {
    const TorchCommands* torch = TorchCommandsOrReport("train");
    *exit_code = torch == nullptr ? kExitUsage : torch->train(*args);
  });
}

}  // namespace posevote::apps
