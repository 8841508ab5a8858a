// The voting family: voter/wvwv [DFTr], voter/meanshift [FFB6D, PVN3D], voter/ransac [PVNet].
#pragma once

#include "posevote/plugin/registry.h"
#include "posevote/util/status.h"

namespace posevote::voting {

// Adds the three voter factories to `registry`. Errors: kAlreadyExists when a key is taken.
util::Status RegisterVotingPlugins(plugin::Registry& registry);

}  // namespace posevote::voting
