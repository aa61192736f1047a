#include "export/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>

#include "pipeline/errors.h"
#include "pipeline/sys_error.h"

namespace psm {
namespace {

//! All of `bytes` into a new `path` with POSIX calls, so a failure keeps errno (ENOSPC, EROFS, EDQUOT) for the
//! message. Returns the errno of the first failure, 0 on success.
int write_all(const std::filesystem::path& path, const std::string& bytes) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return errno;
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int err = n < 0 ? errno : EIO;
      ::close(fd);
      return err;
    }
    done += static_cast<std::size_t>(n);
  }
  return ::close(fd) == 0 ? 0 : errno;  // NFS and quotas report late
}

}  // namespace

void write_file_atomically(const std::string& bytes, const std::filesystem::path& file) {
  const std::filesystem::path tmp = file.string() + ".tmp";
  if (const int err = write_all(tmp, bytes); err != 0) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw OutputError("cannot write " + file.string() + ": " + std::strerror(err));
  }
  std::error_code ec;
  std::filesystem::rename(tmp, file, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw OutputError("cannot rename " + tmp.string() + " to " + file.string() + ": " + ec.message());
  }
}

}  // namespace psm
