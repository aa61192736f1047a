#pragma once
// Shared by the benchmarks that run the psmesh CLI on the real cases of ../shared/data (bench_segment_cases,
// bench_segment_trajectory, bench_seed_robustness; bench_assemble_stability takes the case folders and the quoting):
// their common arguments, which case folders hold an organ with its ground truth and seeds, and shell quoting.
#include <algorithm>
#include <filesystem>
#include <functional>
#include <iostream>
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

//! `cli segment IMAGE --seeds SEEDS -o OUT --progress none --set output.write_work_volume=false`, then `--set S` for
//! each of `sets`: the command line every real-case benchmark runs.
inline std::string segment_command(const std::string& cli, const std::filesystem::path& image,
                                   const std::filesystem::path& seeds, const std::filesystem::path& out,
                                   const std::vector<std::string>& sets) {
  std::string cmd = cli + " segment " + shell_quote(image.string()) + " --seeds " + shell_quote(seeds.string()) +
                    " -o " + shell_quote(out.string()) + " --progress none --set output.write_work_volume=false";
  for (const auto& s : sets) cmd += " --set " + shell_quote(s);
  return cmd;
}

//! The arguments every real-case benchmark takes: [DATA_DIR] [--organ ORGAN] [--set group.key=value ...].
struct CaseArgs {
  std::filesystem::path data;
  std::string organ = "liver";
  std::vector<std::string> sets;
};

//! Parses argv into CaseArgs (data defaults to `default_data`); a flag with a value that is not one of them goes to
//! `own(flag, value)`, which returns whether it took it. Returns false, with a message naming `name`, on an unknown
//! --option and when the data folder has no README.md.
inline bool parse_case_args(int argc, char** argv, const std::filesystem::path& default_data, const char* name,
                            CaseArgs& args, const std::function<bool(const std::string&, const char*)>& own = {}) {
  args.data = default_data;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--organ" && i + 1 < argc)
      args.organ = argv[++i];
    else if (a == "--set" && i + 1 < argc)
      args.sets.push_back(argv[++i]);
    else if (i + 1 < argc && own && own(a, argv[i + 1]))
      ++i;
    else if (a.rfind("--", 0) == 0) {
      std::cerr << name << ": unknown option " << a << " (or it needs a value); see the comment at the top of " << name
                << ".cpp\n";
      return false;
    } else
      args.data = a;
  }
  if (std::filesystem::exists(args.data / "README.md")) return true;
  std::cerr << name << ": no evaluation data at " << args.data << "\n";
  return false;
}

}  // namespace psm::bench
