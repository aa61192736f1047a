// Soak (issue 9): N consecutive whole-pipeline runs in one process through the C++ API (psmesh/psmesh.h), each into
// the same asset folder with force = true, printing the resident memory after every run. Memory must stay flat: a
// leak or unbounded cache shows as a rising curve.
//
//   build/psmesh phantom -o /tmp/soak/ph --size 96 80 32 --spacing 1.8 1.8 5
//   build/bench/bench_soak /tmp/soak/ph/phantom.nii.gz /tmp/soak/ph/liver_seeds.mrk.json /tmp/soak/out
//       --runs 200 --config tests/fixtures/fast_config.json --csv /tmp/soak/rss.csv (one command)
//
// (`make soak` does both.) Exit code 0 when every run succeeded and the resident memory after the last run is within
// 10 % + 16 MiB of that after run 10 (the allocator's working set settles over the first runs); 1 otherwise.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "pipeline/limits.h"  // current_rss_mb: the same reading as the run watchdog's
#include "psmesh/psmesh.h"

namespace {

int usage() {
  std::cerr << "usage: bench_soak EXAM SEEDS OUTPUT_DIR [--runs N] [--config FILE] [--csv FILE]\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) return usage();
  psmesh::RunRequest request;
  request.exam = argv[1];
  request.seed_files = {argv[2]};
  request.output_dir = argv[3];
  request.force = true;
  int runs = 200;
  std::string csv;
  for (int i = 4; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--runs" && i + 1 < argc)
      runs = std::atoi(argv[++i]);
    else if (a == "--config" && i + 1 < argc)
      request.config_files.emplace_back(argv[++i]);
    else if (a == "--csv" && i + 1 < argc)
      csv = argv[++i];
    else
      return usage();
  }
  if (runs < 1) return usage();
  std::vector<double> rss;
  std::ofstream out;
  if (!csv.empty()) {
    out.open(csv);
    out << "run,wall_s,rss_mb,peak_rss_mb\n";
  }
  const double before = psm::current_rss_mb();
  for (int r = 1; r <= runs; ++r) {
    const psmesh::RunResult result = psmesh::run(request);
    if (!result.ok) {
      std::cerr << "run " << r << " failed (exit code " << result.exit_code << "): " << result.error << "\n";
      return 1;
    }
    rss.push_back(psm::current_rss_mb());
    if (out) out << r << "," << result.wall_s << "," << rss.back() << "," << result.peak_rss_mb << "\n" << std::flush;
    std::printf("run %d/%d: %.2f s, resident %.1f MiB (peak %.1f MiB)\n", r, runs, result.wall_s, rss.back(),
                result.peak_rss_mb);
    std::fflush(stdout);
  }
  const std::size_t settle = std::min<std::size_t>(10, rss.size()) - 1;
  const double start = rss[settle], end = rss.back();
  const double lo = *std::min_element(rss.begin() + static_cast<long>(settle), rss.end());
  const double hi = *std::max_element(rss.begin() + static_cast<long>(settle), rss.end());
  std::printf(
      "soak: %d runs; resident before the first run %.1f MiB, after run %zu %.1f MiB, after the last %.1f MiB "
      "(%+.1f %%); range after run %zu: %.1f-%.1f MiB\n",
      runs, before, settle + 1, start, end, 100.0 * (end - start) / start, settle + 1, lo, hi);
  const bool flat = end <= 1.10 * start + 16.0;
  std::printf("soak: memory %s\n", flat ? "flat" : "GROWS");
  return flat ? 0 : 1;
}
