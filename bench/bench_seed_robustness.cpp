// How much the segmentation depends on where exactly the user clicks (a benchmark, not a test: it prints, it does not
// assert). For every case of ../shared/data with a liver: `psmesh segment` with the case's own seeds, then `--trials`
// more times with every seed moved by a random offset of at most `--radius-mm` within the exam's slice plane (the
// plane of its first two grid axes, where a user clicks) and kept inside the ground truth, as a user's clicks might
// land; each mask scored against the ground truth. The five fixed seed sets of ../shared/data are what the defaults
// are measured on; this measures what the next exam's clicks will meet. Deterministic (std::mt19937, --seed).
//
//   build/bench/bench_seed_robustness [DATA_DIR] [--organ liver] [--trials 6] [--radius-mm 8] [--seed 1]
//                                     [--set group.key=value ...] [--json FILE]
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "bench/real_cases.h"
#include "pipeline/resources.h"
#include "stages/evaluate/metrics.h"
#include "stages/ingest/read_exam.h"
#include "stages/ingest/read_seeds.h"

namespace fs = std::filesystem;
using namespace psm;

namespace {

using bench::shell_quote;

//! Uniform in [0, 1) from the generator's raw output (std::uniform_real_distribution differs between libraries).
double uniform(std::mt19937& rng) { return (static_cast<double>(rng()) + 0.5) / 4294967296.0; }

bool inside(const Mask& truth, const Vec3& lps) {
  const Vec3 c = truth.grid.lps_to_index(lps);
  std::int64_t ijk[3];
  for (int a = 0; a < 3; ++a) {
    ijk[a] = std::llround(c[a]);
    if (ijk[a] < 0 || ijk[a] >= truth.grid.size[a]) return false;
  }
  return truth.at(ijk[0], ijk[1], ijk[2]) != 0;
}

//! Every seed moved by up to radius_mm in the plane of the grid's axes 0 and 1, inside the truth (a seed with no such
//! position in 1000 draws stays).
OrganSeeds perturbed(const OrganSeeds& seeds, const Mask& truth, double radius_mm, std::mt19937& rng) {
  OrganSeeds out = seeds;
  const Mat3& d = truth.grid.direction;
  const Vec3 u{d[0][0], d[1][0], d[2][0]}, v{d[0][1], d[1][1], d[2][1]};
  for (Seed& s : out.points)
    for (int attempt = 0; attempt < 1000; ++attempt) {
      const double r = radius_mm * std::sqrt(uniform(rng)), t = 2.0 * M_PI * uniform(rng);
      const Vec3 q = s.lps_mm + (r * std::cos(t)) * u + (r * std::sin(t)) * v;
      if (inside(truth, q)) {
        s.lps_mm = q;
        break;
      }
    }
  return out;
}

struct Score {
  bool ok = false;
  double dice = 0.0, assd_mm = 0.0;
};

Score segment(const fs::path& image, const fs::path& seeds, const fs::path& out, const Mask& truth,
              const std::string& organ, const std::vector<std::string>& sets, const fs::path& err) {
  const std::string cmd = bench::segment_command(PSMESH_CLI_PATH, image, seeds, out, sets);
  if (const int rc = std::system((cmd + " 2>" + shell_quote(err.string())).c_str()); rc != 0) {
    std::ifstream text(err);
    std::cerr << "psmesh segment --seeds " << seeds << " failed (" << rc << "): " << text.rdbuf() << "\n";
    return {};
  }
  const SegmentationMetrics m = compare_masks(read_mask(out / (organ + "_mask.nii.gz")), truth);
  return {true, m.dice, m.assd_mm};
}

}  // namespace

int main(int argc, char** argv) {
  psm::tune_allocator();  // as psmesh main() does
  bench::CaseArgs args;
  std::string json_out;
  int trials = 6;
  double radius_mm = 8.0;
  unsigned rng_seed = 1;
  const auto own = [&](const std::string& flag, const char* value) {
    if (flag == "--json")
      json_out = value;
    else if (flag == "--trials")
      trials = std::max(0, std::atoi(value));
    else if (flag == "--radius-mm")
      radius_mm = std::atof(value);
    else if (flag == "--seed")
      rng_seed = static_cast<unsigned>(std::atol(value));
    else
      return false;
    return true;
  };
  if (!bench::parse_case_args(argc, argv, PSMESH_DATA_DIR, "bench_seed_robustness", args, own)) return 2;
  const fs::path& data = args.data;
  const std::string& organ = args.organ;
  const std::vector<std::string>& sets = args.sets;
  const fs::path work = fs::temp_directory_path() / ("psmesh_bench_seeds_" + std::to_string(::getpid()));
  fs::create_directories(work);
  std::cout << "seeds moved by up to " << radius_mm << " mm in the slice plane, inside the ground truth; " << trials
            << " trials a case (rng seed " << rng_seed << ")\n";
  std::cout << std::left << std::setw(22) << "case" << std::right << std::setw(9) << "own" << std::setw(9) << "mean"
            << std::setw(8) << "sd" << std::setw(8) << "min" << std::setw(8) << "max" << std::setw(11) << "ASSD mean"
            << "  Dice per trial\n";
  nlohmann::json all = nlohmann::json::array();
  double sum_mean = 0.0, sum_min = 0.0;
  int cases_done = 0;
  for (const fs::path& c : bench::cases_with_organ(data, organ)) {
    const Mask truth = read_mask(c / (organ + ".nii.gz"));
    const SeedSet own_seeds = read_markups_json(c / (organ + "_seeds.mrk.json"), organ);
    const fs::path err = work / "stderr.txt";
    const Score base =
        segment(c / "image.nii.gz", c / (organ + "_seeds.mrk.json"), work / "own", truth, organ, sets, err);
    std::mt19937 rng(rng_seed);
    std::vector<Score> scores;
    for (int t = 0; t < trials; ++t) {
      const std::string n = std::to_string(t);
      const fs::path seeds = work / ("seeds_" + n + ".mrk.json"), out = work / ("trial_" + n);
      write_markups_json(perturbed(own_seeds.at(0), truth, radius_mm, rng), seeds);
      scores.push_back(segment(c / "image.nii.gz", seeds, out, truth, organ, sets, err));
    }
    double mean = 0.0, mean_assd = 0.0, lo = 1.0, hi = 0.0;
    int ok = 0;
    std::string list;
    for (const Score& s : scores) {
      std::ostringstream one;
      if (s.ok) {
        ++ok;
        mean += s.dice;
        mean_assd += s.assd_mm;
        lo = std::min(lo, s.dice);
        hi = std::max(hi, s.dice);
        one << std::fixed << std::setprecision(3) << s.dice;
      } else {
        one << "failed";
      }
      if (!list.empty()) list += ' ';
      list += one.str();
    }
    if (ok > 0) {
      mean /= ok;
      mean_assd /= ok;
    }
    double var = 0.0;
    for (const Score& s : scores)
      if (s.ok) var += (s.dice - mean) * (s.dice - mean);
    const double sd = ok > 1 ? std::sqrt(var / (ok - 1)) : 0.0;
    std::cout << std::left << std::setw(22) << c.filename().string() << std::right << std::fixed << std::setprecision(3)
              << std::setw(9) << (base.ok ? base.dice : NAN) << std::setw(9) << mean << std::setw(8) << sd
              << std::setw(8) << lo << std::setw(8) << hi << std::setprecision(2) << std::setw(11) << mean_assd << "  "
              << list << (ok < trials ? "  (" + std::to_string(trials - ok) + " failed)" : "") << "\n";
    nlohmann::json dice = nlohmann::json::array();
    for (const Score& s : scores) dice.push_back(s.ok ? nlohmann::json(s.dice) : nlohmann::json(nullptr));
    all.push_back({{"case", c.filename().string()},
                   {"own_seeds_dice", base.ok ? nlohmann::json(base.dice) : nullptr},
                   {"trials", trials},
                   {"radius_mm", radius_mm},
                   {"failed", trials - ok},
                   {"dice", dice},
                   {"mean_dice", ok > 0 ? nlohmann::json(mean) : nullptr},
                   {"sd_dice", ok > 1 ? nlohmann::json(sd) : nullptr},
                   {"min_dice", ok > 0 ? nlohmann::json(lo) : nullptr},
                   {"max_dice", ok > 0 ? nlohmann::json(hi) : nullptr},
                   {"mean_assd_mm", ok > 0 ? nlohmann::json(mean_assd) : nullptr}});
    if (ok > 0) {
      sum_mean += mean;
      sum_min += lo;
      ++cases_done;
    }
  }
  if (cases_done > 0)
    std::cout << "over " << cases_done << " cases: mean of the trial means " << std::fixed << std::setprecision(3)
              << sum_mean / cases_done << ", mean of the worst trials " << sum_min / cases_done << "\n";
  fs::remove_all(work);
  if (!json_out.empty()) std::ofstream(json_out) << all.dump(1) << "\n";
  return 0;
}
