// Cost of the segment stage's deformation alone: deform() on a procedural 256 x 256 x 256 volume of 1 mm isotropic
// voxels (64 MiB of floats), with 4 quad-spheres of side 32 (4 x 6144 = 24576 vertices), the Auto CT feature
// predicates and every other DeformOptions field at its default. Target (the issue): under 1 s in total on the 2-core
// development machine.
//
// The volume, built once outside the timed region: an organ-like blob (the union of four rotated, overlapping
// ellipsoids) of intensity 100 with a one-voxel linear partial-volume ramp at its surface, background 0, a curved
// bright tube (a "vessel", radius 3 mm, intensity 160, same ramp) inside it so that rays cross bright runs, then
// white Gaussian noise of sigma 5 from std::mt19937 seeded 20240611. Not smoothed: the Auto predicates (percentile
// window, gradient threshold) scale with the in-sphere spread, so smoothing would not make the noise rarer relative to
// them, only correlate it along the rays (longer false-feature runs). Four seeds lie well inside the blob, 45-91 mm
// apart and at least 18 mm from the tube; the fixture checks this and aborts otherwise.
//
// Cases: BM_Deform4Spheres/threads:N (N = iteration.threads, 0 = all cores), BM_Deform1Sphere (seed 0 alone).
// Counters (per deform() call; wall seconds unless named otherwise):
//   total_s    DeformResult::wall_s (setup + iterations); setup_s = the part before the first iteration (spheres,
//              radii, feature fit, one LaplacianSolver per sphere)
//   iter_ms    mean wall time of one iteration; iters = iterations run, converged = 1 when converged
//   steps_s    sum of IterationRecord::mesh_steps_s (the parallel per-mesh steps 1-6)
//   search_s, checks_s, solve_s  sums of search_cpu_s, checks_cpu_s, solve_cpu_s: each mesh's own wall time of
//              that step, summed over meshes (so with several meshes on 2 cores they add up to more than steps_s;
//              under load they include time the worker was preempted)
//   intermesh_s, guard_s  the cross-mesh steps 7 and 8
//   peak_rss_MB  psm::peak_rss_mb(), the process's peak so far (monotone over the run)
//   deform_peak_MB  VmHWM after resetting it through /proc/self/clear_refs just before the case (includes the volume,
//              volume_MB)
// After the benchmarks, the IterationRecords of the first BM_Deform4Spheres run are printed as a table to stdout:
// search length, mean and 99th-percentile displacement (mm), wall ms of the iteration, search/checks/solve ms summed
// over meshes, intermesh and guard wall ms, guard rounds and reverted vertices, then the label counts.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "pipeline/parallel.h"
#include "pipeline/resources.h"
#include "stages/segment/deform.h"
#include "stages/segment/segment_stage.h"

namespace {

using namespace psm;

constexpr std::int64_t kSize = 256;
const Vec3 kOrigin{-127.5, -150.0, -300.0};  // LPS mm of voxel (0,0,0); the volume centre is kOrigin + 127.5
constexpr double kBlob = 100.0, kTube = 160.0, kNoiseSigma = 5.0, kTubeRadiusMm = 3.0;
constexpr unsigned kNoiseSeed = 20240611;

Mat3 rotation(int axis, double degrees) {
  const double t = degrees * std::numbers::pi / 180.0, c = std::cos(t), s = std::sin(t);
  const int a = (axis + 1) % 3, b = (axis + 2) % 3;
  Mat3 R = identity3();
  R[a][a] = c;
  R[a][b] = -s;
  R[b][a] = s;
  R[b][b] = c;
  return R;
}

struct Ellipsoid {
  Vec3 centre;     //!< mm, relative to the volume centre
  Vec3 semi_axes;  //!< mm, along the local axes
  Mat3 rotation;   //!< columns = local axes in the volume frame
};

// Shapes in mm relative to the volume centre (the grid is 1 mm isotropic with identity direction).
const std::array<Ellipsoid, 4> kLobes{{
    {{-20, 0, 0}, {70, 45, 40}, rotation(2, 15)},
    {{40, 15, -5}, {45, 35, 35}, rotation(1, 20)},
    {{-35, -25, 15}, {35, 30, 30}, rotation(0, 10)},
    {{10, -10, 30}, {40, 30, 22}, rotation(2, -10)},
}};
const std::array<Vec3, 5> kTubePath{{{-65, 18, 8}, {-40, 28, 2}, {-10, 24, -12}, {20, 0, -22}, {45, -12, -14}}};
const std::array<Vec3, 4> kSeeds{{{-50, 5, -5}, {40, 15, -5}, {-35, -30, 20}, {5, -10, 30}}};

//! Approximate signed distance (mm, < 0 inside) to an ellipsoid: (q - 1) / |grad q| with q the ellipsoidal radius;
//! exact on the surface to first order, which is all the partial-volume ramp needs.
double ellipsoid_distance(const Ellipsoid& e, const Vec3& p) {
  const Vec3 x = mul(transpose(e.rotation), p - e.centre);
  Vec3 u{}, g{};
  for (int a = 0; a < 3; ++a) {
    u[a] = x[a] / e.semi_axes[a];
    g[a] = u[a] / e.semi_axes[a];
  }
  const double q = norm(u);
  if (q < 1e-9) return -std::min({e.semi_axes[0], e.semi_axes[1], e.semi_axes[2]});
  return (q - 1.0) / (norm(g) / q);
}

double blob_distance(const Vec3& p) {
  double d = std::numeric_limits<double>::infinity();
  for (const Ellipsoid& e : kLobes) d = std::min(d, ellipsoid_distance(e, p));
  return d;
}

double tube_distance(const Vec3& p) {
  double d = std::numeric_limits<double>::infinity();
  for (std::size_t s = 0; s + 1 < kTubePath.size(); ++s) {
    const Vec3 a = kTubePath[s], ab = kTubePath[s + 1] - a;
    const double t = std::clamp(dot(p - a, ab) / dot(ab, ab), 0.0, 1.0);
    d = std::min(d, norm(p - a - t * ab));
  }
  return d - kTubeRadiusMm;
}

//! Fraction of a voxel inside a surface at signed distance d (mm): a one-voxel linear ramp.
double inside_fraction(double d) { return std::clamp(0.5 - d, 0.0, 1.0); }

Volume make_volume() {
  Grid g;
  g.size = {kSize, kSize, kSize};
  g.origin_mm = kOrigin;
  Volume v(g, 0.0f);
  std::mt19937 rng(kNoiseSeed);
  std::normal_distribution<double> noise(0.0, kNoiseSigma);
  const double c = 0.5 * static_cast<double>(kSize - 1);
  for (std::int64_t k = 0; k < kSize; ++k)
    for (std::int64_t j = 0; j < kSize; ++j)
      for (std::int64_t i = 0; i < kSize; ++i) {
        const Vec3 p{static_cast<double>(i) - c, static_cast<double>(j) - c, static_cast<double>(k) - c};
        const double fb = inside_fraction(blob_distance(p));
        double value = kBlob * fb;
        if (fb > 0.0) value += (kTube - value) * inside_fraction(tube_distance(p));
        v.at(i, j, k) = static_cast<float>(value + noise(rng));
      }
  return v;
}

Vec3 seed_lps(std::size_t s) {
  const double c = 0.5 * static_cast<double>(kSize - 1);
  return kOrigin + Vec3{c, c, c} + kSeeds[s];
}

const Volume& volume() {
  static const Volume v = [] {
    for (std::size_t s = 0; s < kSeeds.size(); ++s) {
      const double depth = -blob_distance(kSeeds[s]), tube = tube_distance(kSeeds[s]) + kTubeRadiusMm;
      double nearest = std::numeric_limits<double>::infinity();
      for (std::size_t t = 0; t < kSeeds.size(); ++t)
        if (t != s) nearest = std::min(nearest, norm(kSeeds[s] - kSeeds[t]));
      if (depth < 18.0 || tube < 18.0 || nearest < 30.0) {
        std::fprintf(stderr, "bench_deform: seed %zu: depth %.1f mm, tube axis %.1f mm, next seed %.1f mm\n", s, depth,
                     tube, nearest);
        std::abort();
      }
    }
    for (const Vec3& p : kTubePath)
      if (blob_distance(p) > -(kTubeRadiusMm + 3.0)) {  // 3 mm of tissue around the tube's ends
        std::fprintf(stderr, "bench_deform: tube point (%g, %g, %g) is not inside the blob\n", p[0], p[1], p[2]);
        std::abort();
      }
    return make_volume();
  }();
  return v;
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

//! The IterationRecords of the first 4-sphere run, printed after the benchmarks.
struct TableRun {
  std::string name;
  DeformResult result;
};
std::optional<TableRun>& table_run() {
  static std::optional<TableRun> r;
  return r;
}

void run_deform(benchmark::State& state, std::size_t spheres, int threads) {
  const Volume& v = volume();  // built on first use, before the timed loop
  std::vector<SphereSeed> seeds;
  for (std::size_t s = 0; s < spheres; ++s) seeds.push_back({0, seed_lps(s)});
  DeformOptions options;
  options.sphere.side = 32;
  options.features = feature_options_for(FeatureProfile::Auto, Modality::CT, {});
  options.iteration.threads = threads;

  reset_peak_rss();
  double total = 0, setup = 0, iters = 0, converged = 0, steps = 0, search = 0, checks = 0, solve = 0, inter = 0,
         guard = 0;
  std::size_t vertices = 0;
  for (auto _ : state) {
    DeformResult r;
    try {
      r = deform(v, seeds, 1, options);
    } catch (const std::exception& e) {
      state.SkipWithError(e.what());
      break;
    }
    double iterations_wall = 0;
    for (const IterationRecord& rec : r.history) {
      iterations_wall += rec.wall_s;
      steps += rec.mesh_steps_s;
      search += rec.search_cpu_s;
      checks += rec.checks_cpu_s;
      solve += rec.solve_cpu_s;
      inter += rec.intermesh_s;
      guard += rec.guard_s;
    }
    total += r.wall_s;
    setup += r.wall_s - iterations_wall;
    iters += r.iterations;
    converged += r.converged ? 1 : 0;
    vertices = 0;
    for (const DeformedMesh& m : r.meshes) vertices += m.positions_lps_mm.size();
    if (spheres == 4 && !table_run())
      table_run() = TableRun{"BM_Deform4Spheres/threads:" + std::to_string(threads), std::move(r)};
  }
  const double n = std::max<double>(1.0, static_cast<double>(state.iterations()));
  state.counters["spheres"] = static_cast<double>(spheres);
  state.counters["vertices"] = static_cast<double>(vertices);
  state.counters["threads_used"] = resolve_threads(threads, 1 << 30);
  state.counters["iters"] = iters / n;
  state.counters["converged"] = converged / n;
  state.counters["total_s"] = total / n;
  state.counters["setup_s"] = setup / n;
  state.counters["iter_ms"] = iters > 0 ? 1e3 * (total - setup) / iters : 0.0;
  state.counters["steps_s"] = steps / n;
  state.counters["search_s"] = search / n;
  state.counters["checks_s"] = checks / n;
  state.counters["solve_s"] = solve / n;
  state.counters["intermesh_s"] = inter / n;
  state.counters["guard_s"] = guard / n;
  state.counters["peak_rss_MB"] = peak_rss_mb();
  state.counters["deform_peak_MB"] = status_mb("VmHWM");
  state.counters["volume_MB"] = static_cast<double>(v.voxels.size() * sizeof(float)) / (1024.0 * 1024.0);
}

void BM_Deform4Spheres(benchmark::State& state) { run_deform(state, 4, static_cast<int>(state.range(0))); }
void BM_Deform1Sphere(benchmark::State& state) { run_deform(state, 1, 0); }

void print_table(const TableRun& run) {
  const DeformResult& r = run.result;
  std::printf(
      "\nPer-iteration records of %s (%d iterations, %s, total %.3f s; times: wall ms, search/checks/solve "
      "summed over meshes)\n",
      run.name.c_str(), r.iterations, r.converged ? "converged" : "not converged", r.wall_s);
  std::printf("%4s %9s %8s %8s %8s %8s %8s %8s %8s %8s %3s %5s  %6s %6s %6s %6s %6s\n", "it", "search_mm", "mean_mm",
              "p99_mm", "wall_ms", "srch_ms", "chck_ms", "solv_ms", "intr_ms", "guard_ms", "rnd", "revrt", "free",
              "solit", "flip", "isect", "static");
  for (const IterationRecord& it : r.history)
    std::printf("%4d %9.2f %8.4f %8.4f %8.1f %8.1f %8.1f %8.1f %8.1f %8.1f %3d %5lld  %6lld %6lld %6lld %6lld %6lld\n",
                it.iteration, it.search_length_mm, it.mean_displacement_mm, it.p99_displacement_mm, 1e3 * it.wall_s,
                1e3 * it.search_cpu_s, 1e3 * it.checks_cpu_s, 1e3 * it.solve_cpu_s, 1e3 * it.intermesh_s,
                1e3 * it.guard_s, it.guard_rounds, static_cast<long long>(it.guard_reverted),
                static_cast<long long>(it.labels.free), static_cast<long long>(it.labels.solitary),
                static_cast<long long>(it.labels.flipping), static_cast<long long>(it.labels.mesh_intersecting),
                static_cast<long long>(it.labels.fixed));
  double wall = 0, search = 0, checks = 0, solve = 0, inter = 0, guard = 0;
  for (const IterationRecord& it : r.history) {
    wall += it.wall_s;
    search += it.search_cpu_s;
    checks += it.checks_cpu_s;
    solve += it.solve_cpu_s;
    inter += it.intermesh_s;
    guard += it.guard_s;
  }
  std::printf(
      "sum: iterations %.3f s wall (setup %.3f s); search %.3f s, checks %.3f s, solve %.3f s (per-mesh, "
      "summed), intermesh %.3f s, guard %.3f s\n",
      wall, r.wall_s - wall, search, checks, solve, inter, guard);
  for (const DeformedMesh& m : r.meshes)
    std::printf("mesh %d: initial radius %.2f mm\n", m.seed_index, m.initial_radius_mm);
}

}  // namespace

BENCHMARK(BM_Deform4Spheres)
    ->ArgName("threads")
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime()
    ->Iterations(1);
BENCHMARK(BM_Deform1Sphere)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(1);

int main(int argc, char** argv) {
  psm::tune_allocator();  // as psmesh main() does
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  if (table_run()) print_table(*table_run());
  return 0;
}
