// Segmentation accuracy and time on the real cases of ../shared/data (a benchmark, not a test: it prints, it does not
// assert). For every case with a liver: `psmesh segment image --seeds liver_seeds.mrk.json` with the default
// configuration of the modality (no per-case tuning), then Dice, ASSD and the other SLIVER07 metrics against the
// case's liver mask, the deformation's iterations and times, and the whole command's wall time.
//
//   build/bench/bench_segment_cases [DATA_DIR] [--organ liver] [--set group.key=value ...] [--json FILE]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include <unistd.h>

#include "pipeline/resources.h"
#include "bench/real_cases.h"
#include "stages/evaluate/metrics.h"
#include "stages/ingest/read_exam.h"

namespace fs = std::filesystem;
using namespace psm;

namespace {

using bench::shell_quote;

}  // namespace

int main(int argc, char** argv) {
  psm::tune_allocator();  // as psmesh main() does
  bench::CaseArgs args;
  std::string json_out;
  const auto own = [&](const std::string& flag, const char* value) {
    if (flag != "--json") return false;
    json_out = value;
    return true;
  };
  if (!bench::parse_case_args(argc, argv, PSMESH_DATA_DIR, "bench_segment_cases", args, own)) return 2;
  const fs::path& data = args.data;
  const std::string& organ = args.organ;
  const std::vector<std::string>& sets = args.sets;
  const std::vector<fs::path> cases = bench::cases_with_organ(data, organ);
  const fs::path work = fs::temp_directory_path() / ("psmesh_bench_segment_" + std::to_string(::getpid()));
  fs::create_directories(work);
  nlohmann::json all = nlohmann::json::array();
  std::cout << std::left << std::setw(22) << "case" << std::right << std::setw(8) << "dice" << std::setw(10)
            << "ASSD mm" << std::setw(10) << "RMSSD" << std::setw(10) << "MaxSD" << std::setw(9) << "RVD %"
            << std::setw(7) << "iters" << std::setw(10) << "deform s" << std::setw(9) << "total s" << "  features\n";
  for (const fs::path& c : cases) {
    const fs::path out = work / c.filename();
    const std::string cmd =
        bench::segment_command(PSMESH_CLI_PATH, c / "image.nii.gz", c / (organ + "_seeds.mrk.json"), out, sets);
    const auto t0 = std::chrono::steady_clock::now();
    const int rc = std::system((cmd + " 2>" + shell_quote((work / "stderr.txt").string())).c_str());
    const double total_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (rc != 0) {
      std::ifstream err(work / "stderr.txt");
      std::cout << std::left << std::setw(22) << c.filename().string() << " failed (" << rc << "): " << err.rdbuf()
                << "\n";
      continue;
    }
    const SegmentationMetrics m = compare_masks(read_mask(out / (organ + "_mask.nii.gz")), read_mask(c / (organ + ".nii.gz")));
    nlohmann::json report;
    std::ifstream(out / "report.json") >> report;
    nlohmann::json seg;
    for (const auto& s : report.at("stages"))
      if (s.at("name") == "segment") seg = s;
    const auto& mt = seg.at("metrics");
    const double deform_s = mt.at("deform_wall_s").get<double>();
    const int iters = mt.at("iterations").get<int>();
    const std::string features = mt.at("organs").at(0).at("features").get<std::string>();
    std::cout << std::left << std::setw(22) << c.filename().string() << std::right << std::fixed << std::setprecision(3)
              << std::setw(8) << m.dice << std::setprecision(2) << std::setw(10) << m.assd_mm << std::setw(10)
              << m.rmssd_mm << std::setw(10) << m.max_sd_mm << std::setprecision(1) << std::setw(9) << m.rvd_percent
              << std::setw(7) << iters << std::setprecision(2) << std::setw(10) << deform_s << std::setw(9) << total_s
              << "  " << features << "\n";
    all.push_back({{"case", c.filename().string()}, {"dice", m.dice}, {"assd_mm", m.assd_mm}, {"rmssd_mm", m.rmssd_mm},
                   {"max_sd_mm", m.max_sd_mm}, {"rvd_percent", m.rvd_percent}, {"voe_percent", m.voe_percent},
                   {"iterations", iters}, {"converged", mt.at("converged")}, {"deform_wall_s", deform_s},
                   {"segment_command_wall_s", total_s}, {"features", features}, {"time_s", mt.at("time_s")}});
  }
  fs::remove_all(work);
  if (!json_out.empty()) std::ofstream(json_out) << all.dump(1) << "\n";
  return 0;
}
