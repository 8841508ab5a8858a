// The fusion family: fusion/dftr [DFTr] and fusion/ffb6d [FFB6D] (stage blocks), fusion/densefusion [DFTr, PVN3D] and
// fusion/concat [FFB6D] (final fusions). Torch-free header: each PluginInfo is built in the
// translation unit of its implementation, so that torch is compiled in as few TUs as possible.
#pragma once

#include "posevote/plugin/registry.h"
#include "posevote/util/status.h"

namespace posevote::fusion {

// Adds the fusion factories (dftr, densefusion, concat, ffb6d) to `registry`. Errors: kAlreadyExists when a key is taken.
util::Status RegisterFusionPlugins(plugin::Registry& registry);

plugin::PluginInfo DftrPluginInfo();         // dftr.cc
plugin::PluginInfo DenseFusionPluginInfo();  // densefusion.cc
plugin::PluginInfo ConcatPluginInfo();       // densefusion.cc
plugin::PluginInfo Ffb6dPluginInfo();        // ffb6d.cc

}  // namespace posevote::fusion
