// posevote: keypoint-voting 6D object pose estimation from RGB-D frames.
#include <cstdlib>
#include <exception>
#include <iostream>
#include <new>
#include <string>

#include <CLI/CLI.hpp>

#include "commands.h"
#include "cli_util.h"
#include "posevote/util/interrupt.h"

int main(int argc, char** argv) {
  // SIGINT/SIGTERM: a message, temporaries removed, 130/143; SIGXFSZ: a write error (util/interrupt.h).
  posevote::util::InstallInterruptHandlers("posevote");
  // No torch here: the commands that need it open libposevote_cli_torch.so, which configures
  // torch's threads as it loads (torch_commands.h; docs/blas.md).
  CLI::App app{"posevote: keypoint-voting 6D object pose estimation (DFTr, FFB6D, PVN3D) from RGB-D frames"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("posevote ") + POSEVOTE_VERSION);
  // Before the subcommand: the loader reads POSEVOTE_ALLOW_UNTRUSTED_PLUGINS when it is made.
  app.add_flag_callback(
      "--allow-untrusted-plugins", [] { ::setenv("POSEVOTE_ALLOW_UNTRUSTED_PLUGINS", "1", 1); },
      "load plugin folders and libraries that are relative, not owned by root or you, or writable by others "
      "(docs/plugins.md, \"Security model\")");
  int exit_code = posevote::apps::kExitOk;
  posevote::apps::AddConfigCommands(app, &exit_code);
  posevote::apps::AddDoctorCommand(app, &exit_code);
  posevote::apps::AddVoteBenchCommand(app, &exit_code);
  posevote::apps::AddSynthCommand(app, &exit_code);
  posevote::apps::AddKeypointsCommand(app, &exit_code);
  posevote::apps::AddModelCommands(app, &exit_code);
  posevote::apps::AddEvalCommand(app, &exit_code);
  posevote::apps::AddRunCommand(app, &exit_code);
  posevote::apps::AddWeightsCommand(app, &exit_code);
  posevote::apps::AddDemoCommand(app, &exit_code);  // the shipped network (torch builds) or oracle fields
#ifdef POSEVOTE_WITH_TORCH
  posevote::apps::AddTrainCommand(app, &exit_code);
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : posevote::apps::kExitUsage;
  } catch (const std::bad_alloc&) {
    // Readers name the file they were reading when memory ran out (kResourceExhausted); this is
    // everything else: the stage is the command.
    std::string command = "posevote";
    for (const CLI::App* sub : app.get_subcommands()) command += " " + sub->get_name();
    std::cerr << "error: " << command << ": out of memory (std::bad_alloc); give it more memory or a smaller input\n";
    return posevote::apps::kExitFailure;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return posevote::apps::kExitFailure;
  }
  return exit_code;
}
