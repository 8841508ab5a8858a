// How a posevote process ends on a signal (docs/reliability.md, "Signals and write failures"):
//   SIGINT, SIGTERM  a message on stderr, the registered temporary files removed
//                    (util::RemoveTemporaryFiles: every util::WriteFileAtomically in flight), and
//                    exit status 128 + signal (130, 143). Files already renamed into place are
//                    complete; an output that records its own completion (a synth dataset's
//                    posevote_dataset.json) still says it is incomplete.
//   SIGXFSZ          ignored, so that a write past the file size limit (`ulimit -f`) fails with
//                    EFBIG and is reported as an error naming the file, instead of killing the
//                    process with a truncated file.
#pragma once

namespace posevote::util {

// Installs the handlers above for the whole process (call once, early in main). `program`
// starts the message ("posevote: interrupted by SIGTERM, 1 temporary file removed"); it must
// outlive the process (a string literal).
void InstallInterruptHandlers(const char* program);

}  // namespace posevote::util
