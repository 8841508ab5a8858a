#include "posevote/plugin/abi.h"
#include "predictors/register.h"

POSEVOTE_PLUGIN_LIBRARY("predictors", posevote::predictors::RegisterPredictorPlugins)
