#include "pipeline/staged_output.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <signal.h>
#include <stdio.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

#include "pipeline/errors.h"

namespace psm {
namespace {

namespace fs = std::filesystem;

std::string sys_error(int err) { return std::strerror(err); }

bool process_alive(long pid) { return pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM); }

//! Removes "<parent>/.<name>.psmesh-{staging,old}-<pid>" folders whose process is gone.
void remove_stale(const fs::path& parent, const std::string& name) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(parent, ec)) {
    const std::string f = e.path().filename().string();
    for (const std::string kind : {"staging", "old"}) {
      const std::string prefix = "." + name + ".psmesh-" + kind + "-";
      if (!f.starts_with(prefix)) continue;
      const long pid = std::strtol(f.c_str() + prefix.size(), nullptr, 10);
      if (!process_alive(pid)) fs::remove_all(e.path(), ec);
    }
  }
}

}  // namespace

StagedOutput::StagedOutput(fs::path final_dir) {
  if (final_dir.empty()) throw OutputError("no output folder given (-o DIR)");
  final_ = fs::absolute(final_dir).lexically_normal();
  if (final_.filename().empty()) final_ = final_.parent_path();
  std::error_code ec;
  const fs::path parent = final_.parent_path();
  if (fs::exists(final_, ec)) {
    if (!fs::is_directory(final_, ec)) throw OutputError("output path exists and is not a folder: " + final_.string());
    if (!fs::is_empty(final_, ec) && !fs::exists(final_ / "report.json", ec))
      throw OutputError("output folder " + final_.string() +
                        " is not empty and holds no psmesh report.json: refusing to replace it; choose a new or "
                        "empty folder");
  }
  fs::create_directories(parent, ec);
  if (ec) throw OutputError("cannot create output folder " + parent.string() + ": " + ec.message());
  remove_stale(parent, final_.filename().string());
  staging_ = parent / ("." + final_.filename().string() + ".psmesh-staging-" + std::to_string(::getpid()));
  fs::remove_all(staging_, ec);
  if (::mkdir(staging_.c_str(), 0755) != 0)
    throw OutputError("output folder " + parent.string() + " is not writable: " + sys_error(errno));
  // A probe file: mkdir can succeed where files cannot be written (quota, some read-only mounts).
  const fs::path probe = staging_ / ".write-probe";
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0 || ::write(fd, "ok", 2) != 2 || ::close(fd) != 0) {
    const int err = errno;
    fs::remove_all(staging_, ec);
    throw OutputError("output folder " + parent.string() + " is not writable: " + sys_error(err));
  }
  fs::remove(probe, ec);
}

StagedOutput::~StagedOutput() {
  if (committed_) return;
  std::error_code ec;
  fs::remove_all(staging_, ec);
}

void StagedOutput::commit() {
  std::error_code ec;
  if (!fs::exists(final_, ec)) {
    if (::rename(staging_.c_str(), final_.c_str()) != 0)
      throw OutputError("cannot move the output into " + final_.string() + ": " + sys_error(errno));
    committed_ = true;
    return;
  }
  if (::renameat2(AT_FDCWD, staging_.c_str(), AT_FDCWD, final_.c_str(), RENAME_EXCHANGE) == 0) {
    committed_ = true;
    fs::remove_all(staging_, ec);  // now holds the previous output
    return;
  }
  // File systems without RENAME_EXCHANGE: two renames; a crash between them leaves the old output at `old`.
  const fs::path old = final_.parent_path() / ("." + final_.filename().string() + ".psmesh-old-" + std::to_string(::getpid()));
  if (::rename(final_.c_str(), old.c_str()) != 0)
    throw OutputError("cannot replace " + final_.string() + ": " + sys_error(errno));
  if (::rename(staging_.c_str(), final_.c_str()) != 0) {
    const int err = errno;
    ::rename(old.c_str(), final_.c_str());
    throw OutputError("cannot move the output into " + final_.string() + ": " + sys_error(err));
  }
  committed_ = true;
  fs::remove_all(old, ec);
}

}  // namespace psm
