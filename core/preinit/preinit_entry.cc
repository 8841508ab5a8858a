// Linked into every posevote executable (an object library, not libposevote_core: the dynamic
// loader runs .preinit_array entries of the executable alone, before any shared library's
// initialisers). libgomp reads OMP_WAIT_POLICY and OpenBLAS reads OPENBLAS_THREAD_TIMEOUT in their
// own initialisers, so the thread policy's load-time parts must be in the environment by then
// (util/thread_policy.h).
#include "posevote/util/thread_policy.h"

__attribute__((section(".preinit_array"), used)) static void (*const posevote_preinit_entry)(int, char**, char**) =
    &posevote::util::posevote_apply_load_time_thread_policy;
