// The subcommands of the posevote command line. Each Add*Command registers its options on
// `app` and, when it runs, writes the process exit code to `*exit_code`:
//   0 success, 1 the work failed (bad input data, a failing stage), 2 bad usage or config.
#pragma once

#include <CLI/CLI.hpp>

#include "posevote/nn/distributed.h"  // torch-free

namespace posevote::apps {

void AddConfigCommands(CLI::App& app, int* exit_code);  // check-config, dump-config, plugins
void AddDoctorCommand(CLI::App& app, int* exit_code);   // doctor
void AddVoteBenchCommand(CLI::App& app, int* exit_code);  // vote-bench
void AddDemoCommand(CLI::App& app, int* exit_code);     // demo
void AddSynthCommand(CLI::App& app, int* exit_code);    // synth
void AddKeypointsCommand(CLI::App& app, int* exit_code);  // keypoints
void AddModelCommands(CLI::App& app, int* exit_code);     // model check, dataset add-object
void AddEvalCommand(CLI::App& app, int* exit_code);     // eval
void AddRunCommand(CLI::App& app, int* exit_code);      // run
void AddWeightsCommand(CLI::App& app, int* exit_code);  // weights inspect, weights import (torch)
#ifdef POSEVOTE_WITH_TORCH
void AddTrainCommand(CLI::App& app, int* exit_code);    // train
#endif

// --dist-url, --world-size, --rank, --dist-backend, --dist-timeout (nn/distributed.h; train).
void AddDistributedOptions(CLI::App* cmd, nn::DistributedFlags* flags);

}  // namespace posevote::apps
