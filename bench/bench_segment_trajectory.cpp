// Accuracy along the deformation on the real cases of ../shared/data (a benchmark, not a test: it prints, it does not
// assert). For every case with the organ and its seeds: `psmesh segment --set output.dump_iterations=true` with the
// default configuration (plus any --set), then every --every-th iteration's meshes of the organ are rasterised on the
// exam grid (organ_mask, seam gap as the segment stage's default) and compared with the ground truth. It answers
// "does the accuracy peak before the last iteration, and when", which a stop rule must know.
//
//   build/bench/bench_segment_trajectory [DATA_DIR] [--case NAME] [--organ liver] [--every 10]
//                                        [--set group.key=value ...] [--csv FILE]
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench/real_cases.h"
#include "export/ply.h"
#include "stages/evaluate/metrics.h"
#include "stages/ingest/read_exam.h"
#include "stages/segment/organ_mask.h"

namespace fs = std::filesystem;
using namespace psm;

namespace {

using bench::shell_quote;

bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

}  // namespace

int main(int argc, char** argv) {
  bench::CaseArgs args;
  std::string csv_out, only;
  int every = 10;
  const auto own = [&](const std::string& flag, const char* value) {
    if (flag == "--case")
      only = value;
    else if (flag == "--every")
      every = std::max(1, std::atoi(value));
    else if (flag == "--csv")
      csv_out = value;
    else
      return false;
    return true;
  };
  if (!bench::parse_case_args(argc, argv, PSMESH_DATA_DIR, "bench_segment_trajectory", args, own)) return 2;
  const fs::path& data = args.data;
  const std::string& organ = args.organ;
  const std::vector<std::string>& sets = args.sets;
  const std::vector<fs::path> cases = bench::cases_with_organ(data, organ, only);
  const fs::path work = fs::temp_directory_path() / ("psmesh_bench_trajectory_" + std::to_string(::getpid()));
  fs::create_directories(work);
  std::ofstream csv;
  if (!csv_out.empty()) {
    csv.open(csv_out);
    csv << "case,iteration,dice,assd_mm,rvd_percent,mean_displacement_mm,p99_displacement_mm,volume_change_rel\n";
  }
  for (const fs::path& c : cases) {
    const fs::path out = work / c.filename();
    std::vector<std::string> dump_and_sets{"output.dump_iterations=true"};  // the user's --set after it, as before
    dump_and_sets.insert(dump_and_sets.end(), sets.begin(), sets.end());
    const std::string cmd = bench::segment_command(PSMESH_CLI_PATH, c / "image.nii.gz", c / (organ + "_seeds.mrk.json"),
                                                   out, dump_and_sets);
    const int rc = std::system((cmd + " 2>" + shell_quote((work / "stderr.txt").string())).c_str());
    if (rc != 0) {
      std::ifstream err(work / "stderr.txt");
      std::cout << c.filename().string() << " failed (" << rc << "): " << err.rdbuf() << "\n";
      continue;
    }
    const Mask reference = read_mask(c / (organ + ".nii.gz"));
    nlohmann::json history;
    std::ifstream(out / "segment" / "history.json") >> history;
    const auto& records = history.at("history");
    // The segment stage's default seam gap, 3 work voxels; the work voxel is the exam's smallest spacing unless a
    // --set changes preprocess.resample.target_spacing_mm.
    const double seam_gap_mm = 3.0 * reference.grid.min_spacing_mm();
    std::vector<fs::path> iterations;
    for (const auto& e : fs::directory_iterator(out / "segment" / "iterations")) iterations.push_back(e.path());
    std::sort(iterations.begin(), iterations.end());
    std::cout << c.filename().string() << " (" << iterations.size() << " iterations, converged "
              << history.at("converged") << ")\n"
              << std::setw(6) << "iter" << std::setw(8) << "dice" << std::setw(9) << "ASSD mm" << std::setw(9)
              << "RVD %" << std::setw(11) << "mean d mm" << std::setw(10) << "p99 d mm" << std::setw(9) << "dV/V %\n";
    for (std::size_t k = 0; k < iterations.size(); ++k) {
      if (k % static_cast<std::size_t>(every) != 0 && k + 1 != iterations.size()) continue;
      std::vector<SurfaceMesh> meshes;
      for (const auto& e : fs::directory_iterator(iterations[k]))
        if (starts_with(e.path().filename().string(), organ + "_")) meshes.push_back(read_ply(e.path()).mesh);
      const int iteration = std::stoi(iterations[k].filename().string());
      const Mask mask = organ_mask(meshes, reference.grid, {.seam_gap_mm = seam_gap_mm}).mask;
      const SegmentationMetrics m = compare_masks(mask, reference);
      double mean_d = 0, p99_d = 0, dv = 0;
      for (const auto& r : records)
        if (r.at("iteration").get<int>() == iteration) {
          mean_d = r.at("mean_displacement_mm").get<double>();
          p99_d = r.at("p99_displacement_mm").get<double>();
          dv = r.at("volume_change_rel").get<double>();
        }
      std::cout << std::setw(6) << iteration << std::fixed << std::setprecision(3) << std::setw(8) << m.dice
                << std::setprecision(2) << std::setw(9) << m.assd_mm << std::setprecision(1) << std::setw(9)
                << m.rvd_percent << std::setprecision(3) << std::setw(11) << mean_d << std::setw(10) << p99_d
                << std::setw(9) << 100.0 * dv << "\n"
                << std::defaultfloat;
      if (csv)
        csv << c.filename().string() << "," << iteration << "," << m.dice << "," << m.assd_mm << "," << m.rvd_percent
            << "," << mean_d << "," << p99_d << "," << dv << "\n";
    }
  }
  fs::remove_all(work);
  return 0;
}
