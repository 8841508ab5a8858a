// The C entry points of libposevote_voting.so (see posevote/plugin/abi.h).
#include "posevote/plugin/abi.h"
#include "voting/register.h"

POSEVOTE_PLUGIN_LIBRARY("voting", posevote::voting::RegisterVotingPlugins)
