#pragma once
// Third-party readers run in a child process. GDCM assert()s, aborts and allocates what a hostile file declares
// (fuzz/regressions/exam_dicom/); in a child that costs the child, and psmesh reports a clear error instead of dying.
#include <cstddef>
#include <functional>
#include <string>

namespace psm {

//! Memory shared with a child of run_isolated (mmap MAP_SHARED | MAP_ANONYMOUS): the child writes, the parent reads
//! after the child has ended. Zero-filled; not copyable.
class SharedBuffer {
 public:
  explicit SharedBuffer(std::size_t bytes);
  ~SharedBuffer();
  SharedBuffer(const SharedBuffer&) = delete;
  SharedBuffer& operator=(const SharedBuffer&) = delete;
  void* data() const { return data_; }
  std::size_t size() const { return size_; }

 private:
  void* data_ = nullptr;
  std::size_t size_ = 0;
};

struct IsolationOptions {
  //! What the child does, for error messages: "reading the DICOM headers of /x/series".
  std::string what;
  //! What the child may allocate beyond what it inherits (RLIMIT_DATA), MiB; 0: no cap. Not applied in sanitizer
  //! builds (their shadow memory counts against it).
  std::size_t memory_limit_mib = 0;
};

//! Runs `work` in a forked child process and returns the string it returns (the payload; results too large for it go
//! through a SharedBuffer made before the call). A psm::Error thrown by `work` is rethrown here with its kind and
//! message; another exception becomes InternalError. A child that dies (a signal: an assert(), a crash; an exit
//! without an answer: out of memory) is an IoError naming options.what and the cause. The child dies with its parent
//! (PR_SET_PDEATHSIG), so a timed-out run that ends the process leaves no reader behind.
std::string run_isolated(const std::function<std::string()>& work, const IsolationOptions& options);

//! False in sanitizer builds, where IsolationOptions::memory_limit_mib is not applied.
bool isolated_memory_cap_applies();

}  // namespace psm
