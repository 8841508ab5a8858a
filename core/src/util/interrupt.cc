#include "posevote/util/interrupt.h"

#include <unistd.h>

#include <csignal>
#include <cstring>

#include "posevote/util/files.h"

namespace posevote::util {
namespace {

const char* g_program = "posevote";

// write(2) of a NUL-terminated string; async-signal-safe.
void Put(const char* text) {
  const std::size_t size = std::strlen(text);
  std::size_t done = 0;
  while (done < size) {
    const ssize_t n = ::write(STDERR_FILENO, text + done, size - done);
    if (n <= 0) return;
    done += static_cast<std::size_t>(n);
  }
}

extern "C" void OnInterrupt(int signal) {
  const int removed = RemoveTemporaryFiles();
  char count[16] = {};
  int n = removed, i = 0;
  char reversed[16] = {};
  do {
    reversed[i++] = static_cast<char>('0' + n % 10);
    n /= 10;
  } while (n > 0 && i < 15);
  for (int j = 0; j < i; ++j) count[j] = reversed[i - 1 - j];
  Put("\n");
  Put(g_program);
  Put(signal == SIGINT ? ": interrupted by SIGINT, " : ": terminated by SIGTERM, ");
  Put(count);
  Put(removed == 1 ? " temporary file removed\n" : " temporary files removed\n");
  ::_exit(128 + signal);
}

}  // namespace

void InstallInterruptHandlers(const char* program) {
  g_program = program;
  struct sigaction action {};
  action.sa_handler = OnInterrupt;
  sigfillset(&action.sa_mask);  // one handler at a time
  action.sa_flags = 0;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  struct sigaction ignore {};
  ignore.sa_handler = SIG_IGN;
  sigemptyset(&ignore.sa_mask);
  sigaction(SIGXFSZ, &ignore, nullptr);
}

}  // namespace posevote::util
