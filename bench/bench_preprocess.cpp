// Preprocessing cost on a clinical-size CT: 512 x 512 x 200 voxels of 0.7 x 0.7 x 1.5 mm (the procedural phantom).
// Measures ingest (NIfTI read), ROI + isotropic resampling, smoothing of the isotropic ROI and the whole preprocess(),
// in wall time, with the process's peak RSS (ru_maxrss, monotone over the run) and the peak RSS during the benchmark
// itself (VmHWM after resetting it through /proc/self/clear_refs; includes the fixtures held in memory).
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "samples/phantom.h"
#include "stages/ingest/read_exam.h"
#include "stages/preprocess/preprocess.h"

namespace {

using namespace psm;

double ru_maxrss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // kB on Linux
}

double status_mb(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string k = std::string(key) + ":";
  while (std::getline(in, line))
    if (line.rfind(k, 0) == 0) return std::stod(line.substr(k.size())) / 1024.0;  // "VmHWM:  123 kB"
  return 0.0;
}

void reset_peak_rss() { std::ofstream("/proc/self/clear_refs") << "5"; }

void memory_counters(benchmark::State& state, double rss_before_mb) {
  state.counters["peak_rss_MB"] = ru_maxrss_mb();
  state.counters["bench_peak_MB"] = status_mb("VmHWM");
  state.counters["fixture_MB"] = rss_before_mb;
}

//! The phantom exam and the liver seeds, built once.
struct Fixture {
  Exam exam;
  SeedSet seeds;
};

const Fixture& fixture() {
  static const Fixture f = [] {
    Phantom p = make_phantom(PhantomOptions{.size = {512, 512, 200}, .spacing_mm = {0.7, 0.7, 1.5}});
    Fixture x;
    x.exam = std::move(p.exam);
    for (auto& organ : p.seeds)
      if (organ.organ == "liver") x.seeds.push_back(organ);
    if (x.seeds.empty()) x.seeds = p.seeds;
    return x;
  }();
  return f;
}

const std::filesystem::path& nifti_file() {
  static const std::filesystem::path file = [] {
    const std::filesystem::path f = std::filesystem::temp_directory_path() / "psmesh_bench_preprocess.nii";
    write_volume(fixture().exam.image, f);
    return f;
  }();
  return file;
}

void BM_Ingest(benchmark::State& state) {
  const auto& file = nifti_file();
  const double before = status_mb("VmRSS");
  reset_peak_rss();
  for (auto _ : state) {
    Exam e = read_exam(file, IngestOptions{});
    benchmark::DoNotOptimize(e.image.voxels.data());
  }
  memory_counters(state, before);
  state.counters["file_MB"] = static_cast<double>(std::filesystem::file_size(file)) / (1024.0 * 1024.0);
}

void BM_Roi(benchmark::State& state) {
  const Fixture& f = fixture();
  const CropOptions crop{};
  const double before = status_mb("VmRSS");
  reset_peak_rss();
  int steps = 0;
  IndexBox roi;
  for (auto _ : state) {
    roi = grow_roi_to_organ(f.exam.image, f.seeds, seed_roi(f.exam.image.grid, f.seeds, crop.margin_mm), crop, &steps);
    benchmark::DoNotOptimize(roi);
  }
  memory_counters(state, before);
  state.counters["growth_steps"] = steps;
  state.counters["roi_Mvox"] = static_cast<double>(crop_grid(f.exam.image.grid, roi).voxel_count()) / 1e6;
}

void BM_CropResample(benchmark::State& state) {
  const Fixture& f = fixture();
  const CropOptions crop{};
  const double before = status_mb("VmRSS");
  reset_peak_rss();
  double out_mvox = 0.0;
  for (auto _ : state) {
    const IndexBox roi =
        grow_roi_to_organ(f.exam.image, f.seeds, seed_roi(f.exam.image.grid, f.seeds, crop.margin_mm), crop, nullptr);
    const Grid iso = isotropic_grid(crop_grid(f.exam.image.grid, roi), f.exam.image.grid.min_spacing_mm());
    Volume v = resample_trilinear(f.exam.image, iso);
    out_mvox = static_cast<double>(v.voxels.size()) / 1e6;
    benchmark::DoNotOptimize(v.voxels.data());
  }
  memory_counters(state, before);
  state.counters["out_Mvox"] = out_mvox;
}

//! The cropped isotropic ROI, built once (for the smoothing benchmark).
const Volume& work_volume() {
  static const Volume v = [] {
    PreprocessOptions o;
    o.smooth.method = SmoothMethod::None;
    return preprocess(fixture().exam, fixture().seeds, o).volume;
  }();
  return v;
}

//! Smoothing of the isotropic ROI by one method (the argument); ns_per_voxel_iter is wall time per voxel and
//! diffusion iteration.
void BM_Smooth(benchmark::State& state) {
  const auto method = static_cast<SmoothMethod>(state.range(0));
  const Volume& work = work_volume();
  const double before = status_mb("VmRSS");
  reset_peak_rss();
  SmoothReport report;
  const SmoothOptions options{.method = method};
  double seconds = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    Volume v = work;
    state.ResumeTiming();
    const auto t0 = std::chrono::steady_clock::now();
    report = smooth_anisotropic(v, options);
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(v.voxels.data());
  }
  memory_counters(state, before);
  const double voxels = static_cast<double>(work.voxels.size());
  state.counters["Mvox"] = voxels / 1e6;
  state.counters["mean_abs_change_HU"] = report.mean_abs_change;
  state.counters["ns_per_voxel_iter"] =
      seconds * 1e9 / (voxels * options.iterations * static_cast<double>(state.iterations()));
}

void BM_Preprocess(benchmark::State& state) {
  const Fixture& f = fixture();
  const double before = status_mb("VmRSS");
  reset_peak_rss();
  PreprocessResult r;
  for (auto _ : state) {
    r = preprocess(f.exam, f.seeds, PreprocessOptions{});
    benchmark::DoNotOptimize(r.volume.voxels.data());
  }
  memory_counters(state, before);
  state.counters["growth_steps"] = r.roi_growth_steps;
  state.counters["out_Mvox"] = static_cast<double>(r.volume.voxels.size()) / 1e6;
}

}  // namespace

BENCHMARK(BM_Ingest)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);
BENCHMARK(BM_Roi)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);
BENCHMARK(BM_CropResample)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);
// psmesh's Perona-Malik diffusion (the default), ITK's curvature and ITK's gradient filter on the same ROI;
// --benchmark_filter=BM_Smooth runs these only.
BENCHMARK(BM_Smooth)
    ->Arg(static_cast<int>(SmoothMethod::PeronaMalik))
    ->Arg(static_cast<int>(SmoothMethod::CurvatureAnisotropic))
    ->Arg(static_cast<int>(SmoothMethod::GradientAnisotropic))
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);
BENCHMARK(BM_Preprocess)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

BENCHMARK_MAIN();
