// Running the posevote binary (POSEVOTE_EXE) as a user would, for the command-line tests
// (tests/apps/cli_test.cc, tests/distributed/scale_out_cli_test.cc).
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace posevote::testing {

struct CliRun {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};

// `env` (e.g. "WORLD_SIZE=2 RANK=0") is put before the command.
inline CliRun Posevote(const std::string& args, const std::string& env = "") {
  const std::string command = env + (env.empty() ? "" : " ") + std::string(POSEVOTE_EXE) + " " + args + " 2>&1";
  CliRun run;
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return run;
  std::array<char, 4096> buffer{};
  while (std::fgets(buffer.data(), buffer.size(), pipe) != nullptr) run.output += buffer.data();
  const int status = pclose(pipe);
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return run;
}

inline bool Contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

}  // namespace posevote::testing
