// Writing files so that nobody ever sees them half-written: the bytes go to a temporary file in
// the same folder (NAME.tmp.PID), are flushed to the disk, and the temporary is renamed over NAME
// (atomic on POSIX file systems). A failure (no space, a file size limit, a missing folder)
// removes the temporary and leaves any earlier NAME as it was.
#pragma once

#include <filesystem>
#include <string_view>

#include "posevote/util/status.h"

namespace posevote::util {

// Errors: kIoError naming `path` and the OS reason.
Status WriteFileAtomically(const std::filesystem::path& path, std::string_view bytes);

}  // namespace posevote::util
