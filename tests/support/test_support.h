#pragma once
// Shared helpers for the Catch2 suites: fresh temporary folders, running the psmesh CLI, real-data location.
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace psm::test {

//! A fresh, empty folder for one test (under the build tree), removed and recreated on each call.
std::filesystem::path fresh_dir(const std::string& name);

struct CliResult {
  int exit_code = -1;
  std::string out;  //!< stdout
  std::string err;  //!< stderr
};

//! Runs the built psmesh executable with `args` (no shell interpretation), capturing stdout and stderr.
CliResult run_cli(const std::vector<std::string>& args);

//! Starts the built psmesh executable with `args` without waiting for it: stdout and stderr into the files, stdin
//! /dev/null. Returns its pid (for waitpid, kill).
int spawn_cli(const std::vector<std::string>& args, const std::filesystem::path& out_file,
              const std::filesystem::path& err_file);

//! ../shared/data ($PSMESH_DATA, else the configured PSMESH_DATA_DIR). Defined in tests/data/ only.
std::filesystem::path data_dir();

//! Runs `cmd` through /bin/sh (popen): (exit status, stdout); -1 when it could not run or was killed.
std::pair<int, std::string> run_shell(const std::string& cmd);

//! Whole file as bytes.
std::string read_file(const std::filesystem::path& file);

}  // namespace psm::test
