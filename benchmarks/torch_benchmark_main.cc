// main() of the benchmarks that run LibTorch networks (network_benchmark, fusion_benchmark,
// distributed_benchmark): the process's thread policy first, as the posevote executable applies
// it (util/thread_policy.h: start over once with OMP_WAIT_POLICY=ACTIVE unless the environment
// sets it or POSEVOTE_REEXEC=0), so that what they time is what `posevote run` runs.
#include <benchmark/benchmark.h>

#include <iostream>
#include <string>

#include "posevote/util/thread_policy.h"

int main(int argc, char** argv) {
  std::string reexec_error;
  posevote::util::ReexecForWaitPolicy(argv, &reexec_error);
  if (!reexec_error.empty()) std::cerr << "warning: could not start over with OMP_WAIT_POLICY=ACTIVE: " << reexec_error << "\n";
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
