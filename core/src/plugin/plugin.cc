#include "posevote/plugin/plugin.h"

namespace posevote::plugin {
// Out of line so that Plugin's vtable and typeinfo live in libposevote_core alone, which
// makes dynamic_cast work across plugin libraries opened with RTLD_LOCAL.
Plugin::~Plugin() = default;
}  // namespace posevote::plugin
