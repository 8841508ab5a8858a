// doctor: what this posevote process runs on (library versions, BLAS, threads, matmul speed).
#include <Eigen/Core>
#include <nanoflann.hpp>
#include <nlohmann/json.hpp>

#include <iomanip>
#include <iostream>
#include <string>
#include <thread>

#include "cli_util.h"
#include "commands.h"
#include "torch_commands.h"
#include "posevote/util/thread_policy.h"

namespace posevote::apps {

void AddDoctorCommand(CLI::App& app, int* exit_code) {
  struct DoctorArgs {
    bool json = false;
    int matmul_n = 512;
  };
  auto args = std::make_shared<DoctorArgs>();
  CLI::App* cmd = app.add_subcommand("doctor", "print library versions, the BLAS in use, thread counts, matmul speed");
  cmd->add_flag("--json", args->json, "machine-readable output");
  cmd->add_option("--matmul-size", args->matmul_n, "size n of the n×n float32 matmul probe")->check(CLI::Range(16, 4096));
  cmd->callback([args, exit_code] {
    nlohmann::json out;
    out["posevote"] = POSEVOTE_VERSION;
    out["versions"] = {
        {"eigen", std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                      std::to_string(EIGEN_MINOR_VERSION)},
        {"opencv", POSEVOTE_OPENCV_VERSION},
        {"pcl", POSEVOTE_PCL_VERSION},
        {"ceres", POSEVOTE_CERES_VERSION},
        {"yaml-cpp", POSEVOTE_YAML_CPP_VERSION},
        {"nanoflann", std::to_string(NANOFLANN_VERSION >> 8) + "." + std::to_string((NANOFLANN_VERSION >> 4) & 0xf) +
                          "." + std::to_string(NANOFLANN_VERSION & 0xf)},
        {"nlohmann-json", std::to_string(NLOHMANN_JSON_VERSION_MAJOR) + "." +
                              std::to_string(NLOHMANN_JSON_VERSION_MINOR) + "." +
                              std::to_string(NLOHMANN_JSON_VERSION_PATCH)},
        {"cli11", CLI11_VERSION},
    };
    out["hardware_threads"] = std::thread::hardware_concurrency();
#ifdef POSEVOTE_WITH_TORCH
    // torch's half comes from libposevote_cli_torch.so (torch_commands.h), loaded only here.
    std::string torch_error;
    const TorchCommands* torch = LoadTorchCommands(&torch_error);
    nn::TorchRuntimeInfo info;
    util::ThreadPolicy policy;
    if (torch == nullptr) {
      out["versions"]["torch"] = "not loaded: " + torch_error;
    } else {
      info = torch->query_runtime();
      policy = util::CurrentThreadPolicy();  // what ConfigureTorchRuntime applied as the library loaded
      out["versions"]["torch"] = info.torch_version;
      out["blas"] = {{"library", info.blas_library}, {"config", info.blas_config}, {"threads", info.blas_threads}};
      out["threads"] = {{"torch_intraop", info.torch_intraop_threads},
                        {"torch_interop", info.torch_interop_threads},
                        {"openmp_max", info.omp_max_threads},
                        {"blas", info.blas_threads},
                        {"omp_wait_policy", policy.omp_wait_policy.empty() ? "unset" : policy.omp_wait_policy},
                        {"openblas_thread_timeout", policy.blas_timeout.empty() ? "unset" : policy.blas_timeout},
                        {"policy", {{"torch", policy.torch_source}, {"blas", policy.blas_source},
                                    {"omp_wait_policy", policy.wait_source},
                                    {"openblas_thread_timeout", policy.timeout_source}}}};
      out["cuda"] = info.cuda_available;
      out["matmul"] = {{"n", args->matmul_n}, {"gflops", torch->measure_matmul_gflops(args->matmul_n)}};
    }
#else
    out["versions"]["torch"] = "not built (POSEVOTE_WITH_TORCH=OFF)";
#endif
    if (args->json) {
      std::cout << out.dump(2) << "\n";
    } else {
      std::cout << "posevote " << out["posevote"].get<std::string>() << "\n\nlibraries\n";
      for (const auto& [name, version] : out["versions"].items()) {
        std::cout << "  " << std::left << std::setw(14) << name << version.get<std::string>() << "\n";
      }
      std::cout << "\nhardware threads  " << out["hardware_threads"] << "\n";
#ifdef POSEVOTE_WITH_TORCH
      if (torch != nullptr) {
        std::cout << "\nBLAS (torch matmul)\n  library  " << info.blas_library << "\n";
        if (!info.blas_config.empty()) std::cout << "  config   " << info.blas_config << "\n";
        std::cout << "\nthreads\n  torch intra-op  " << info.torch_intraop_threads << "\n  torch inter-op  "
                  << info.torch_interop_threads << "\n  OpenMP max      " << info.omp_max_threads << "\n  OpenBLAS        "
                  << info.blas_threads << "\n  OpenMP wait     "
                  << (policy.omp_wait_policy.empty() ? std::string("unset") : policy.omp_wait_policy)
                  << "\n  policy          " << util::DescribeThreadPolicy(policy)
                  << "\n  (POSEVOTE_TORCH_THREADS sets torch's, POSEVOTE_THREADS OpenBLAS's, OMP_WAIT_POLICY libgomp's,"
                     " OPENBLAS_THREAD_TIMEOUT OpenBLAS's idle spin; docs/blas.md, \"The thread policy\")"
                  << "\n\nCUDA  " << (info.cuda_available ? "available" : "not available") << "\n";
        std::cout << "\nmatmul " << args->matmul_n << "x" << args->matmul_n << " float32  " << std::fixed
                  << std::setprecision(1) << out["matmul"]["gflops"].get<double>() << " GFLOP/s\n";
      }
#endif
    }
    *exit_code = kExitOk;
#ifdef POSEVOTE_WITH_TORCH
    if (torch == nullptr) {
      std::cerr << "error: doctor: " << torch_error << "\n";
      *exit_code = kExitUsage;
    }
#endif
  });
}

}  // namespace posevote::apps
