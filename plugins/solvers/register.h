// The solvers family (libposevote_solvers.so): solver/kabsch, refiner/ceres, refiner/icp.
// RegisterSolverPlugins is the library's register function (entry.cc) and is callable
// directly by tests and static builds. Call it once per registry, from one thread.
#pragma once

#include "posevote/plugin/registry.h"
#include "posevote/util/status.h"

namespace posevote::solvers {

// Adds the three plugins; kAlreadyExists when one of their keys is already registered.
util::Status RegisterSolverPlugins(plugin::Registry& registry);

}  // namespace posevote::solvers
