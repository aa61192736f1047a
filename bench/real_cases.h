#pragma once
// Shared by the benchmarks that run the psmesh CLI on the real cases of ../shared/data (bench_segment_cases,
// bench_segment_trajectory): which case folders hold an organ with its ground truth and seeds, and shell quoting.
#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

namespace psm::bench {

//! Single-quoted for /bin/sh (paths of the data folder and the benchmark's temporary folder hold no quote).
inline std::string shell_quote(const std::string& s) { return "'" + s + "'"; }

//! The case folders under `data` with image.nii.gz, ORGAN.nii.gz and ORGAN_seeds.mrk.json, sorted by name; only the
//! one named `only` when it is not empty.
inline std::vector<std::filesystem::path> cases_with_organ(const std::filesystem::path& data, const std::string& organ,
                                                           const std::string& only = "") {
  std::vector<std::filesystem::path> cases;
  for (const auto& e : std::filesystem::directory_iterator(data))
    if (std::filesystem::exists(e.path() / "image.nii.gz") && std::filesystem::exists(e.path() / (organ + ".nii.gz")) &&
        std::filesystem::exists(e.path() / (organ + "_seeds.mrk.json")) &&
        (only.empty() || e.path().filename() == only))
      cases.push_back(e.path());
  std::sort(cases.begin(), cases.end());
  return cases;
}

}  // namespace psm::bench
