// Writing files so that nobody ever sees them half-written: the bytes go to a temporary file in
// the same folder (NAME.tmp.PID), are flushed to the disk, and the temporary is renamed over NAME
// (atomic on POSIX file systems). A failure (no space, a file size limit, a missing folder)
// removes the temporary and leaves any earlier NAME as it was. While it exists, the temporary is
// registered (ScopedTemporaryFile), so that an interrupting signal removes it too
// (util/interrupt.h). FileLock is the advisory lock a writer holds on an output folder.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "posevote/util/status.h"

namespace posevote::util {

// Errors: kIoError naming `path` and the OS reason.
Status WriteFileAtomically(const std::filesystem::path& path, std::string_view bytes);

// Registers `path` as a temporary file of this process for as long as the object lives:
// RemoveTemporaryFiles (called by the interrupt handlers) unlinks it. The destructor only
// unregisters; removing or renaming the file is the owner's job. Up to 64 registrations at
// once (more are not registered: the write still works, only an interrupt leaves the file).
class ScopedTemporaryFile {
 public:
  explicit ScopedTemporaryFile(const std::filesystem::path& path);
  ~ScopedTemporaryFile();
  ScopedTemporaryFile(const ScopedTemporaryFile&) = delete;
  ScopedTemporaryFile& operator=(const ScopedTemporaryFile&) = delete;

 private:
  int slot_ = -1;
};

// Unlinks every registered temporary file; returns how many were removed. Async-signal-safe
// (unlink and atomics only), so a signal handler may call it.
int RemoveTemporaryFiles() noexcept;

// An exclusive flock(2) on a lock file, held until the object is destroyed (or the process
// ends, whatever ends it). The holder's pid is written into the file so that a refused writer
// can name it. The file itself stays (removing a lock file races with the next locker).
class FileLock {
 public:
  // Creates `path` if needed and takes the lock without waiting. Errors: kFailedPrecondition
  // when another process holds it ("PATH: locked by another process (pid N)"), kIoError when
  // the file cannot be created or locked.
  static Result<FileLock> Acquire(const std::filesystem::path& path);

  FileLock(FileLock&& other) noexcept : fd_(other.fd_) { other.fd_ = -1; }
  FileLock& operator=(FileLock&& other) noexcept;
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;
  ~FileLock();

 private:
  explicit FileLock(int fd) : fd_(fd) {}
  int fd_ = -1;
};

}  // namespace posevote::util
