#include "pipeline/isolated.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>

#include "pipeline/errors.h"
#include "pipeline/sys_error.h"

#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define PSMESH_ISOLATED_SANITIZER 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define PSMESH_ISOLATED_SANITIZER 1
#endif

namespace psm {
namespace {

[[noreturn]] void rethrow(ExitCode code, const std::string& what) {
  switch (code) {
    case ExitCode::Usage:
      throw UsageError(what);
    case ExitCode::Config:
      throw ConfigError(what);
    case ExitCode::InputNotFound:
      throw InputNotFound(what);
    case ExitCode::InputUnreadable:
      throw IoError(what);
    case ExitCode::InvalidExam:
      throw InvalidExam(what);
    case ExitCode::InvalidDicom:
      throw InvalidDicom(what);
    case ExitCode::InvalidSeeds:
      throw InvalidSeeds(what);
    case ExitCode::OutputError:
      throw OutputError(what);
    case ExitCode::PreconditionFailed:
      throw PreconditionError(what);
    case ExitCode::SolverError:
      throw SolverError(what);
    case ExitCode::TopologyError:
      throw TopologyError(what);
    case ExitCode::Cancelled:
      throw Cancelled(what);
    case ExitCode::ResourceLimit:
      throw ResourceLimitError(what);
    case ExitCode::Timeout:
      throw TimeoutError(what);
    default:
      throw Error(code, what);
  }
}

bool write_all(int fd, const std::string& bytes) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += static_cast<std::size_t>(n);
  }
  return true;
}

//! The child's side: run, answer through `fd` ("O" + payload, "E" + code byte + message, "X" + message), end.
[[noreturn]] void child_main(int fd, int err_fd, const std::function<std::string()>& work,
                             const IsolationOptions& options) {
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  ::dup2(err_fd, STDERR_FILENO);  // the reader's messages go to the parent, which keeps the last line of a failure
  ::close(err_fd);
  // A fatal signal ends the child as itself: no crash handler inherited from the program (libFuzzer's, a
  // sanitizer's) reports a contained failure as the program's own.
  for (int sig : {SIGABRT, SIGSEGV, SIGBUS, SIGFPE, SIGILL}) ::signal(sig, SIG_DFL);
#ifndef PSMESH_ISOLATED_SANITIZER
  if (options.memory_limit_mib > 0) {
    // RLIMIT_DATA counts what the child inherited from the parent too: the cap is that plus the allowance.
    unsigned long size = 0, resident = 0, shared = 0, text = 0, lib = 0, data = 0;
    if (FILE* f = std::fopen("/proc/self/statm", "r")) {
      if (std::fscanf(f, "%lu %lu %lu %lu %lu %lu", &size, &resident, &shared, &text, &lib, &data) != 6) data = 0;
      std::fclose(f);
    }
    const rlim_t bytes = static_cast<rlim_t>(data) * static_cast<rlim_t>(::sysconf(_SC_PAGESIZE)) +
                         (static_cast<rlim_t>(options.memory_limit_mib) << 20);
    const rlimit limit{bytes, bytes};
    ::setrlimit(RLIMIT_DATA, &limit);
  }
#else
  (void)options;
#endif
  std::string answer;
  try {
    answer = "O" + work();
  } catch (const Error& e) {
    answer = std::string("E") + static_cast<char>(e.exit_code()) + e.what();
  } catch (const std::bad_alloc&) {
    answer = "Xout of memory";
  } catch (const std::exception& e) {
    answer = std::string("X") + e.what();
  } catch (...) {
    answer = "Xan unknown exception";
  }
  const bool sent = write_all(fd, answer);
  ::close(fd);
  ::_exit(sent ? 0 : 3);  // no destructors, no atexit handlers of the parent's program
}

}  // namespace

bool isolated_memory_cap_applies() {
#ifdef PSMESH_ISOLATED_SANITIZER
  return false;
#else
  return true;
#endif
}

SharedBuffer::SharedBuffer(std::size_t bytes) : size_(bytes) {
  if (bytes == 0) return;
  void* p = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED)
    throw ResourceLimitError("cannot map " + std::to_string(bytes >> 20) + " MiB of shared memory: " + system_reason());
  data_ = p;
}

SharedBuffer::~SharedBuffer() {
  if (data_) ::munmap(data_, size_);
}

//! The last non-empty line of `text`, at most 300 characters: "file.cxx:46: ... Assertion `0' failed."
std::string last_line(const std::string& text) {
  std::size_t end = text.find_last_not_of(" \r\n");
  if (end == std::string::npos) return "";
  const std::size_t begin = text.find_last_of('\n', end);
  std::string line =
      text.substr(begin == std::string::npos ? 0 : begin + 1, end + 1 - (begin == std::string::npos ? 0 : begin + 1));
  if (line.size() > 300) line = line.substr(0, 297) + "...";
  return line;
}

void close_both(int* fds) {
  ::close(fds[0]);
  ::close(fds[1]);
}

std::string run_isolated(const std::function<std::string()>& work, const IsolationOptions& options) {
  int out[2], err[2];
  if (::pipe2(out, O_CLOEXEC) != 0) throw IoError("cannot start " + options.what + ": pipe: " + system_reason());
  if (::pipe2(err, O_CLOEXEC) != 0) {
    const std::string reason = system_reason();
    close_both(out);
    throw IoError("cannot start " + options.what + ": pipe: " + reason);
  }
  const pid_t pid = ::fork();
  if (pid < 0) {
    const std::string reason = system_reason();
    close_both(out);
    close_both(err);
    throw IoError("cannot start " + options.what + ": fork: " + reason);
  }
  if (pid == 0) {
    ::close(out[0]);
    ::close(err[0]);
    child_main(out[1], err[1], work, options);
  }
  ::close(out[1]);
  ::close(err[1]);
  // Both pipes until both close (the child ends): its stderr must not fill up while the answer is read.
  std::string answer, messages;
  pollfd fds[2] = {{out[0], POLLIN, 0}, {err[0], POLLIN, 0}};
  std::string* sinks[2] = {&answer, &messages};
  char buffer[65536];
  int open = 2;
  while (open > 0) {
    if (::poll(fds, 2, -1) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    for (int i = 0; i < 2; ++i) {
      if (fds[i].fd < 0 || fds[i].revents == 0) continue;
      const ssize_t n = ::read(fds[i].fd, buffer, sizeof buffer);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        ::close(fds[i].fd);
        fds[i].fd = -1;
        --open;
        continue;
      }
      sinks[i]->append(buffer, static_cast<std::size_t>(n));
      if (i == 1 && messages.size() > (1u << 20)) messages.erase(0, messages.size() - 4096);
    }
  }
  for (const pollfd& f : fds)
    if (f.fd >= 0) ::close(f.fd);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  const std::string said = last_line(messages);
  const std::string tail = said.empty() ? "" : ": " + said;
  if (WIFSIGNALED(status)) {
    const int sig = WTERMSIG(status);
    throw IoError(options.what + " failed: the reader was ended by signal " + std::to_string(sig) + " (" +
                  ::strsignal(sig) + (sig == SIGABRT ? ", an assertion or abort inside the third-party reader" : "") +
                  "); the input is corrupt or not supported" + tail);
  }
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code != 0 || answer.empty())
    throw IoError(options.what + " failed: the reader exited with status " + std::to_string(code) +
                  " without an answer (out of memory?); the input is corrupt or not supported" + tail);
  if (answer[0] == 'O') return answer.substr(1);
  if (answer[0] == 'E' && answer.size() >= 2) rethrow(static_cast<ExitCode>(answer[1]), answer.substr(2));
  if (answer[0] == 'X' && answer.find("out of memory") == 1)
    throw IoError(options.what + " failed: the reader ran out of memory; the input is corrupt or not supported");
  throw InternalError(options.what + ": unexpected exception in the reader: " + answer.substr(1));
}

}  // namespace psm
