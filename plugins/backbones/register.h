// The backbones family: backbone/resnet34_psp and backbone/randla, the image and point branches
// of [FFB6D] and [DFTr] (docs/references.md §1.2). Torch-free header: the factories live in the torch TUs.
#pragma once

#include "posevote/plugin/registry.h"
#include "posevote/util/status.h"

namespace posevote::backbones {

// Adds both backbone factories to `registry`. Errors: kAlreadyExists when a key is taken.
util::Status RegisterBackbonePlugins(plugin::Registry& registry);

// The single entries (defined in resnet34_psp.cc and randla.cc).
plugin::PluginInfo ResNet34PspInfo();
plugin::PluginInfo RandlaInfo();
plugin::PluginInfo PointNet2Info();  // pointnet2.cc

}  // namespace posevote::backbones
