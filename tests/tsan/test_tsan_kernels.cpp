// ThreadSanitizer tests of the other parallel kernels of psmesh (all on pipeline/parallel.h's run_workers), each run
// with 1, 2 and 4 threads on a small synthetic fixture: the preprocess stage's diffusion and resampling (whose
// Progress sink is called from the workers and, here, feeds a Console as the runner does), rasterization, the mask
// metrics' distance transform and the surface distances (CGAL AABB tree queried from all cores). Results must be
// bit-identical for every thread count; TSan fails the program on a race.
#include <algorithm>
#include <atomic>
#include <catch2/catch.hpp>
#include <cstdio>
#include <mutex>
#include <string>
#include <vector>

#include "pipeline/console.h"
#include "pipeline/errors.h"
#include "pipeline/progress.h"
#include "stages/evaluate/metrics.h"
#include "stages/preprocess/preprocess.h"
#include "stages/segment/quad_sphere.h"
#include "stages/segment/rasterize.h"
#include "stages/validate/surface_distance.h"
#include "support/synthetic_volumes.h"

using namespace psm;

namespace {

test::SyntheticVolume fixture(const std::string& name) { return test::make_synthetic_volume(name, {.voxel_mm = 1.5}); }

SurfaceMesh sphere_mesh(const Vec3& centre, double radius_mm, int side) {
  const QuadSphere s = make_quad_sphere(side);
  return {"ball", place_sphere(s, centre, radius_mm), s.triangles};
}

}  // namespace

TEST_CASE("tsan diffusion: Perona-Malik on 1/2/4 threads is bit-identical", "[tsan][preprocess]") {
  const test::SyntheticVolume f = fixture("ellipsoid");
  Volume one = f.volume;
  const SmoothReport r1 = diffuse_perona_malik_with_threads(one, SmoothOptions{}, 1);
  CHECK(r1.iterations == SmoothOptions{}.iterations);
  CHECK(r1.mean_abs_change > 0.0);
  for (int threads : {2, 4}) {
    INFO(threads << " threads");
    Volume v = f.volume;
    const SmoothReport r = diffuse_perona_malik_with_threads(v, SmoothOptions{}, threads);
    CHECK(v.voxels == one.voxels);
    CHECK(r.mean_abs_change == r1.mean_abs_change);
  }
}

TEST_CASE("tsan resample: workers report progress into a Console, result bit-identical", "[tsan][preprocess]") {
  // The runner's sink: Progress -> Console::progress, called from every resampling worker after each slice. The
  // Console writes JSON lines (to a temporary file) and hands events to a listener, under its mutex.
  const test::SyntheticVolume f = fixture("l_shape");
  const Grid fine = isotropic_grid(f.volume.grid, 0.75);
  const Volume one = resample_trilinear_with_threads(f.volume, fine, 1);
  for (int threads : {2, 4}) {
    INFO(threads << " threads");
    std::FILE* json = std::tmpfile();
    REQUIRE(json != nullptr);
    Console console(ProgressStyle::Json, json);
    std::vector<double> fractions;  // written by the listener, under the Console's mutex
    console.set_listener([&](const ConsoleEvent& e) {
      if (e.kind == ConsoleEvent::Kind::Progress) fractions.push_back(e.fraction);
    });
    console.stage_started("preprocess", 2, 6);
    std::atomic<bool> cancel{false};
    const Progress progress([&console](double x) { console.progress(x); }, &cancel);
    const Volume v = resample_trilinear_with_threads(f.volume, fine, threads, progress.sub(0.0, 1.0));
    console.stage_finished("preprocess", 0.0);
    CHECK(v.voxels == one.voxels);
    // Events are throttled to whole percents and strictly increasing (the Console keeps the order under its lock),
    // and the last slice reports 100 %.
    REQUIRE(fractions.size() >= 2);
    CHECK(std::is_sorted(fractions.begin(), fractions.end()));
    CHECK(std::adjacent_find(fractions.begin(), fractions.end()) == fractions.end());
    CHECK(fractions.back() == 1.0);
    // Every event reached the stream as one JSON line: stage_started + progress events + stage_finished.
    std::rewind(json);
    int lines = 0;
    for (int c = std::fgetc(json); c != EOF; c = std::fgetc(json)) lines += c == '\n';
    std::fclose(json);
    CHECK(lines == static_cast<int>(fractions.size()) + 2);
  }
}

TEST_CASE("tsan resample: a cancel flag set from another thread stops the workers", "[tsan][preprocess]") {
  // The sink sets the flag itself after the first slice; the other workers read it (Progress::cancelled) while
  // they run and the call ends with Cancelled.
  const test::SyntheticVolume f = fixture("l_shape");
  const Grid fine = isotropic_grid(f.volume.grid, 0.5);
  std::atomic<bool> cancel{false};
  std::atomic<int> slices{0};
  const Progress progress(
      [&](double) {
        if (++slices == 1) cancel = true;
      },
      &cancel);
  CHECK_THROWS_AS(resample_trilinear_with_threads(f.volume, fine, 4, progress), Cancelled);
  CHECK(slices.load() >= 1);
  CHECK(slices.load() < fine.size[2]);
}

TEST_CASE("tsan rasterize: two meshes on 1/2/4 threads give the same mask", "[tsan][segment]") {
  const test::SyntheticVolume f = fixture("touching_balls");
  const Vec3 a = f.seeds_lps_mm.front(), b = a + Vec3{test::synthetic::touching_distance_mm, 0, 0};
  const std::vector<SurfaceMesh> meshes{sphere_mesh(a, 15.0, 12), sphere_mesh(b, 15.0, 12)};
  const Mask one = rasterize_meshes(meshes, f.volume.grid, {.labels = {1, 2}, .threads = 1});
  const auto inside = std::count_if(one.voxels.begin(), one.voxels.end(), [](std::uint8_t v) { return v != 0; });
  CHECK(inside > 1000);
  for (int threads : {2, 4}) {
    INFO(threads << " threads");
    CHECK(rasterize_meshes(meshes, f.volume.grid, {.labels = {1, 2}, .threads = threads}).voxels == one.voxels);
    CHECK(
        rasterize_meshes(meshes, f.volume.grid, {.labels = {1, 2}, .fill_rule = FillRule::NonZero, .threads = threads})
            .voxels ==
        rasterize_meshes(meshes, f.volume.grid, {.labels = {1, 2}, .fill_rule = FillRule::NonZero, .threads = 1})
            .voxels);
  }
}

TEST_CASE("tsan metrics: distance transform and mask comparison on 1/2/4 threads", "[tsan][evaluate]") {
  const test::SyntheticVolume f = fixture("c_shape");
  // A test mask: the truth shifted by one voxel along i (so the surface distances are not all zero).
  Mask shifted = f.truth;
  std::fill(shifted.voxels.begin(), shifted.voxels.end(), std::uint8_t{0});
  const Index3 n = f.truth.grid.size;
  for (std::int64_t k = 0; k < n[2]; ++k)
    for (std::int64_t j = 0; j < n[1]; ++j)
      for (std::int64_t i = 1; i < n[0]; ++i) shifted.at(i, j, k) = f.truth.at(i - 1, j, k);
  const Image<double> d1 = squared_distance_transform_mm2(f.truth, 1);
  const SegmentationMetrics m1 = compare_masks(shifted, f.truth, {.threads = 1});
  CHECK(m1.dice > 0.5);
  CHECK(m1.dice < 1.0);
  CHECK(m1.max_sd_mm > 0.0);
  for (int threads : {2, 4}) {
    INFO(threads << " threads");
    CHECK(squared_distance_transform_mm2(f.truth, threads).voxels == d1.voxels);
    const SegmentationMetrics m = compare_masks(shifted, f.truth, {.threads = threads});
    CHECK(m.dice == m1.dice);
    CHECK(m.assd_mm == m1.assd_mm);
    CHECK(m.rmssd_mm == m1.rmssd_mm);
    CHECK(m.max_sd_mm == m1.max_sd_mm);
    CHECK(m.test_surface_voxels == m1.test_surface_voxels);
  }
}

TEST_CASE("tsan surface distance: concurrent AABB-tree queries, repeatable", "[tsan][validate]") {
  // surface_distance runs on all cores (no thread parameter): the CGAL tree is built first and then only queried.
  // Two concentric spheres 2 mm apart: every sample is about 2 mm from the other surface.
  const SurfaceMesh inner = sphere_mesh({0, 0, 0}, 10.0, 16), outer = sphere_mesh({0, 0, 0}, 12.0, 16);
  const SurfaceDistance d = surface_distance(inner, {outer}, 1.0);
  CHECK(d.samples > 1000);
  CHECK(d.mean_mm > 1.9);
  CHECK(d.max_mm < 2.1);
  const SurfaceDistance again = surface_distance(inner, {outer}, 1.0);
  CHECK(again.max_mm == d.max_mm);
  CHECK(again.mean_mm == d.mean_mm);
  CHECK(again.samples == d.samples);
  CHECK(hausdorff_mm(inner, {outer}, 1.0) >= d.max_mm);
}
