// The plugin library's two C entry points (posevote/plugin/abi.h).
#include "posevote/plugin/abi.h"
#include "solvers/register.h"

POSEVOTE_PLUGIN_LIBRARY("solvers", posevote::solvers::RegisterSolverPlugins)
