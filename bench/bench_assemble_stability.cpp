// How stable the assemble stage's result is when the seeds move by far less than a click's precision (a benchmark, not
// a test: it prints, it does not assert). For the bundled phantom (`psmesh phantom`, written to a temporary folder)
// and, with --real, every case of ../shared/data with the organ: `psmesh assemble` with the case's own seeds, then
// `--trials` more times with every seed moved by a random offset of at most `--radius-mm` in any direction. Per run:
// the path that gave the surface (stitch, union, union-wide, mask-surface), its triangles, its volume against the
// partial meshes plus their contact gap, the largest distance from the surface to the partial meshes and from the
// partial meshes' free faces to the surface, and report.json's `time_s` (the paths tried, without the validation and
// the writing); then how often each path ran. The same surface
// from seeds 0.05 mm apart is what a build tool rerunning an exam expects; a path that flips under such moves says
// the stitch is at the edge of its limits there. Deterministic (std::mt19937, --seed).
//
//   build/bench/bench_assemble_stability [DATA_DIR] [--organ liver] [--trials 8] [--radius-mm 0.05] [--seed 1]
//                                        [--real] [--set group.key=value ...] [--json FILE]
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "bench/real_cases.h"
#include "pipeline/resources.h"
#include "stages/ingest/read_seeds.h"

namespace fs = std::filesystem;
using namespace psm;

namespace {

using bench::shell_quote;

//! Uniform in [0, 1) from the generator's raw output (std::uniform_real_distribution differs between libraries).
double uniform(std::mt19937& rng) { return (static_cast<double>(rng()) + 0.5) / 4294967296.0; }

//! Every seed moved by a uniform random point of the ball of radius_mm around it.
OrganSeeds moved(const OrganSeeds& seeds, double radius_mm, std::mt19937& rng) {
  OrganSeeds out = seeds;
  for (Seed& s : out.points) {
    const double z = 2.0 * uniform(rng) - 1.0, t = 2.0 * M_PI * uniform(rng);
    const double r = radius_mm * std::cbrt(uniform(rng)), xy = std::sqrt(std::max(0.0, 1.0 - z * z));
    s.lps_mm = s.lps_mm + Vec3{r * xy * std::cos(t), r * xy * std::sin(t), r * z};
  }
  return out;
}

struct Run {
  bool ok = false;
  std::string path, reason;
  std::int64_t triangles = 0;
  double volume_pct = 0.0, to_parts_mm = 0.0, from_parts_mm = 0.0, time_s = 0.0;
};

Run assemble(const fs::path& image, const fs::path& seeds, const fs::path& out, const std::string& organ,
             const std::vector<std::string>& sets, const fs::path& err) {
  std::string cmd = std::string(PSMESH_CLI_PATH) + " assemble " + shell_quote(image.string()) + " --seeds " +
                    shell_quote(seeds.string()) + " -o " + shell_quote(out.string()) +
                    " --progress none --set output.write_work_volume=false --set output.write_previews=false";
  for (const auto& s : sets) cmd += " --set " + shell_quote(s);
  if (const int rc = std::system((cmd + " 2>" + shell_quote(err.string())).c_str()); rc != 0) {
    std::ifstream text(err);
    std::cerr << "psmesh assemble --seeds " << seeds << " failed (" << rc << "): " << text.rdbuf() << "\n";
    return {};
  }
  // A missing field, or a NaN written as null, makes the run a failed one rather than ending the benchmark.
  const auto number = [](const nlohmann::json& v) { return v.is_number() ? v.get<double>() : NAN; };
  try {
    const nlohmann::json report = nlohmann::json::parse(std::ifstream(out / "report.json"));
    for (const auto& stage : report.at("stages")) {
      if (stage.value("name", "") != "assemble") continue;
      for (const auto& o : stage.at("metrics").at("organs"))
        if (o.value("organ", "") == organ) {
          Run r;
          r.ok = true;
          r.path = o.at("path").get<std::string>();
          r.reason = o.value("fallback_reason", "");
          r.triangles = o.at("triangles").get<std::int64_t>();
          r.volume_pct = number(o.at("volume_vs_parts_and_gap_pct"));
          r.to_parts_mm = number(o.at("distance_to_partial_meshes_mm").at("max"));
          r.from_parts_mm = number(o.at("distance_from_partial_meshes_max_mm"));
          r.time_s = number(o.at("time_s"));
          return r;
        }
    }
    std::cerr << out / "report.json"
              << ": no assemble metrics for organ " << organ << "\n";
  } catch (const nlohmann::json::exception& e) {
    std::cerr << out / "report.json"
              << ": " << e.what() << "\n";
  }
  return {};
}

struct Case {
  std::string name;
  fs::path image, seeds;
};

}  // namespace

int main(int argc, char** argv) {
  psm::tune_allocator();  // as psmesh main() does
  fs::path data = PSMESH_DATA_DIR;
  std::string organ = "liver", json_out;
  std::vector<std::string> sets;
  int trials = 8;
  double radius_mm = 0.05;
  unsigned rng_seed = 1;
  bool real = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool value = i + 1 < argc;
    if (a == "--real")
      real = true;
    else if (a == "--organ" && value)
      organ = argv[++i];
    else if (a == "--set" && value)
      sets.push_back(argv[++i]);
    else if (a == "--json" && value)
      json_out = argv[++i];
    else if (a == "--trials" && value)
      trials = std::max(0, std::atoi(argv[++i]));
    else if (a == "--radius-mm" && value)
      radius_mm = std::atof(argv[++i]);
    else if (a == "--seed" && value)
      rng_seed = static_cast<unsigned>(std::atol(argv[++i]));
    else if (a.rfind("--", 0) == 0) {
      std::cerr << "bench_assemble_stability: unknown option " << a
                << " (or it needs a value); see the comment at the top of bench_assemble_stability.cpp\n";
      return 2;
    } else
      data = a;
  }
  if (real && !fs::exists(data / "README.md")) {
    std::cerr << "bench_assemble_stability: no evaluation data at " << data << "\n";
    return 2;
  }
  const fs::path work = fs::temp_directory_path() / ("psmesh_bench_assemble_" + std::to_string(::getpid()));
  fs::create_directories(work);
  std::vector<Case> cases;
  const fs::path phantom = work / "phantom";
  const std::string make_phantom =
      std::string(PSMESH_CLI_PATH) + " phantom -o " + shell_quote(phantom.string()) + " --progress none >/dev/null";
  if (std::system(make_phantom.c_str()) != 0) {
    std::cerr << "bench_assemble_stability: psmesh phantom failed\n";
    fs::remove_all(work);
    return 1;
  }
  if (fs::exists(phantom / (organ + "_seeds.mrk.json")))
    cases.push_back({"phantom", phantom / "phantom.nii.gz", phantom / (organ + "_seeds.mrk.json")});
  if (real)
    for (const fs::path& c : bench::cases_with_organ(data, organ))
      cases.push_back({c.filename().string(), c / "image.nii.gz", c / (organ + "_seeds.mrk.json")});
  if (cases.empty()) {
    std::cerr << "bench_assemble_stability: no case has seeds for organ " << organ
              << (real ? "" : " (the phantom has liver and kidney_right; --real adds ../shared/data)") << "\n";
    fs::remove_all(work);
    return 2;
  }
  std::cout << organ << ": seeds moved by up to " << radius_mm << " mm in any direction, " << trials
            << " trials a case (rng seed " << rng_seed << ")\n";
  std::cout << std::left << std::setw(22) << "case" << std::setw(8) << "run" << std::setw(14) << "path" << std::right
            << std::setw(10) << "triangles" << std::setw(10) << "vol %" << std::setw(12) << "to parts" << std::setw(12)
            << "from parts" << std::setw(8) << "time s"
            << "  why the paths before failed (start)\n";
  nlohmann::json all = nlohmann::json::array();
  std::map<std::string, int> paths_total;
  for (const Case& c : cases) {
    const SeedSet own = read_markups_json(c.seeds, organ);
    const fs::path err = work / "stderr.txt";
    std::mt19937 rng(rng_seed);
    std::map<std::string, int> paths;
    nlohmann::json runs = nlohmann::json::array();
    for (int t = -1; t < trials; ++t) {
      fs::path seeds = c.seeds;
      if (t >= 0) {
        seeds = work / ("seeds_" + std::to_string(t) + ".mrk.json");
        write_markups_json(moved(own.at(0), radius_mm, rng), seeds);
      }
      const fs::path out = work / ("run_" + std::to_string(t + 1));
      const Run r = assemble(c.image, seeds, out, organ, sets, err);
      fs::remove_all(out);
      std::cout << std::left << std::setw(22) << c.name << std::setw(8) << (t < 0 ? "own" : std::to_string(t + 1));
      if (!r.ok) {
        std::cout << "failed\n";
        ++paths["failed"];
        runs.push_back({{"run", t + 1}, {"ok", false}});
        continue;
      }
      ++paths[r.path];
      std::cout << std::setw(14) << r.path << std::right << std::setw(10) << r.triangles << std::fixed
                << std::setprecision(2) << std::setw(10) << r.volume_pct << std::setw(12) << r.to_parts_mm
                << std::setw(12) << r.from_parts_mm << std::setprecision(1) << std::setw(8) << r.time_s << "  "
                << r.reason.substr(0, 90) << "\n";
      runs.push_back({{"run", t + 1},
                      {"ok", true},
                      {"path", r.path},
                      {"triangles", r.triangles},
                      {"volume_vs_parts_and_gap_pct", r.volume_pct},
                      {"distance_to_partial_meshes_max_mm", r.to_parts_mm},
                      {"distance_from_partial_meshes_max_mm", r.from_parts_mm},
                      {"time_s", r.time_s},
                      {"fallback_reason", r.reason}});
    }
    std::ostringstream line;
    for (const auto& [p, n] : paths) {
      line << (line.tellp() > 0 ? ", " : "") << p << " " << n;
      paths_total[p] += n;
    }
    std::cout << c.name << ": " << line.str() << " of " << trials + 1 << " runs\n";
    all.push_back({{"case", c.name}, {"organ", organ}, {"radius_mm", radius_mm}, {"runs", runs}});
  }
  std::ostringstream total;
  for (const auto& [p, n] : paths_total) total << (total.tellp() > 0 ? ", " : "") << p << " " << n;
  std::cout << "all cases: " << total.str() << "\n";
  fs::remove_all(work);
  if (!json_out.empty()) std::ofstream(json_out) << all.dump(1) << "\n";
  return 0;
}
