#pragma once
// Shared helpers of the libFuzzer targets (fuzz/fuzz_*.cpp): a per-process scratch folder for the inputs that psmesh
// reads from files and the accepted-outcome rule. How an input becomes files: fuzz_inputs.h.
//
// Outcome rule: returning normally or throwing a psm::Error (the typed errors of pipeline/errors.h, each with its exit
// code) is accepted. Anything else is a finding: a crash, an ASan/UBSan report, a leak, an allocation over
// -malloc_limit_mb, or another exception (reported here, then abort(), so libFuzzer keeps the input).
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "fuzz/fuzz_inputs.h"
#include "pipeline/errors.h"

namespace psm::fuzz {

//! $TMPDIR (else /tmp) / psmesh-fuzz-<pid>: created on first use, emptied by clear_scratch(), removed at exit. One
//! folder per process, so parallel jobs (-jobs, -fork) never share files; one fixed set of names per target (speed).
inline const std::filesystem::path& scratch_dir() {
  static const std::filesystem::path dir = [] {
    const char* tmp = std::getenv("TMPDIR");
    std::filesystem::path d = std::filesystem::path(tmp && *tmp ? tmp : "/tmp") /
                              ("psmesh-fuzz-" + std::to_string(static_cast<long>(::getpid())));
    std::filesystem::create_directories(d);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(scratch_dir(), ec);
    });
    return d;
  }();
  return dir;
}

//! Removes everything inside scratch_dir(), so each input starts from the same (empty) folder.
inline void clear_scratch() {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(scratch_dir(), ec))
    std::filesystem::remove_all(entry.path(), ec);
}

//! Writes `bytes` into scratch_dir()/name and returns the path.
inline std::filesystem::path write_scratch(const std::string& name, std::string_view bytes) {
  const std::filesystem::path file = scratch_dir() / name;
  write_bytes(file, bytes);
  return file;
}

inline std::string_view as_text(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

//! PSMESH_FUZZ_VERBOSE=1 in the environment: print each input's outcome (to check what the seed inputs reach).
inline bool verbose() {
  static const bool on = [] {
    const char* v = std::getenv("PSMESH_FUZZ_VERBOSE");
    return v && *v && *v != '0';
  }();
  return on;
}

//! Runs `f`; a psm::Error is an accepted outcome, any other exception a finding (message, then abort()).
template <class F>
void run_accepting_psm_errors(const char* target, F&& f) {
  try {
    f();
    if (verbose()) std::fprintf(stderr, "%s: accepted the input\n", target);
  } catch (const psm::Error& e) {
    // accepted: a clear, typed error
    if (verbose()) std::fprintf(stderr, "%s: psm::Error (exit code %d): %s\n", target, e.exit_code(), e.what());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: FINDING: exception other than psm::Error escaped: %s\n", target, e.what());
    std::abort();
  } catch (...) {
    std::fprintf(stderr, "%s: FINDING: non-std exception escaped\n", target);
    std::abort();
  }
}

}  // namespace psm::fuzz
