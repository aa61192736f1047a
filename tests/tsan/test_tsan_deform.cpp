// ThreadSanitizer tests of the segment stage's deformation (stages/segment/deform.cpp): several spheres deformed on
// small synthetic volumes with 1, 2 and 4 threads. Every thread count runs the real workers (run_workers over meshes,
// search_all and find_self_intersections inside a mesh, the inter-mesh test and the intersection guard over all
// threads); TSan reports any data race (halt_on_error: the program fails), and the results must be bit-identical
// whatever the thread count (deform.h's promise).
#include <atomic>
#include <catch2/catch.hpp>
#include <cstdint>
#include <string>
#include <thread>
#include <vector>

#include "pipeline/errors.h"
#include "stages/preprocess/preprocess.h"
#include "stages/segment/deform.h"
#include "support/synthetic_volumes.h"

using namespace psm;

namespace {

//! The segment stage's options on an exam of unknown modality (feature_options_for(Auto, Unknown): the percentile
//! window alone), with a small sphere and few iterations: TSan slows the loop 5-15 times.
DeformOptions tsan_options(int threads) {
  DeformOptions o;
  o.features.window = o.features.gradient = o.features.gmm = false;
  o.features.percentile = true;
  o.features.combine = FeatureCombine::Any;
  o.sphere.side = 10;
  o.iteration.max_iterations = 8;
  o.iteration.threads = threads;
  return o;
}

//! A fixture at 1.5 mm voxels, smoothed as the preprocess stage does (psmesh's Perona-Malik diffusion, itself run
//! with 2 threads here: the TSan build has no ITK).
test::SyntheticVolume smoothed(const std::string& name) {
  test::SyntheticVolume f = test::make_synthetic_volume(name, {.voxel_mm = 1.5});
  diffuse_perona_malik_with_threads(f.volume, SmoothOptions{}, 2);
  return f;
}

//! Everything deform() returns that could differ between thread counts, compared exactly.
void require_identical(const DeformResult& a, const DeformResult& b, int threads_b) {
  INFO("1 thread vs " << threads_b << " threads");
  REQUIRE(a.meshes.size() == b.meshes.size());
  for (std::size_t m = 0; m < a.meshes.size(); ++m) {
    INFO("mesh " << m);
    CHECK(a.meshes[m].organ == b.meshes[m].organ);
    CHECK(a.meshes[m].initial_radius_mm == b.meshes[m].initial_radius_mm);
    CHECK(a.meshes[m].positions_lps_mm == b.meshes[m].positions_lps_mm);
    CHECK(a.meshes[m].labels == b.meshes[m].labels);
  }
  CHECK(a.iterations == b.iterations);
  CHECK(a.converged == b.converged);
  CHECK(a.organ_contacts == b.organ_contacts);
  REQUIRE(a.history.size() == b.history.size());
  for (std::size_t k = 0; k < a.history.size(); ++k) {
    INFO("iteration " << k);
    const IterationRecord &x = a.history[k], &y = b.history[k];
    CHECK(x.mean_displacement_mm == y.mean_displacement_mm);
    CHECK(x.p99_displacement_mm == y.p99_displacement_mm);
    CHECK(x.max_displacement_mm == y.max_displacement_mm);
    CHECK(x.border_hits == y.border_hits);
    CHECK(x.newly_static == y.newly_static);
    CHECK(x.guard_reverted == y.guard_reverted);
    CHECK(x.guard_static == y.guard_static);
    CHECK(x.labels.free == y.labels.free);
    CHECK(x.labels.solitary == y.labels.solitary);
    CHECK(x.labels.flipping == y.labels.flipping);
    CHECK(x.labels.mesh_intersecting == y.labels.mesh_intersecting);
    CHECK(x.labels.fixed == y.labels.fixed);
  }
}

//! Runs deform with 1, 2 and 4 threads and requires identical results; returns the 1-thread result.
DeformResult deform_across_threads(const test::SyntheticVolume& f, const std::vector<SphereSeed>& seeds, int organs,
                                   DeformOptions o = tsan_options(1)) {
  o.iteration.threads = 1;
  const DeformResult one = deform(f.volume, seeds, organs, o);
  for (int threads : {2, 4}) {
    o.iteration.threads = threads;
    require_identical(one, deform(f.volume, seeds, organs, o), threads);
  }
  return one;
}

}  // namespace

TEST_CASE("tsan deform: three spheres of one organ, 1/2/4 threads, bit-identical", "[tsan][deform]") {
  // c_shape: 3 seeds on the arc. 2 threads: two mesh workers share three meshes (dynamic assignment); 4 threads:
  // three mesh workers, and the inter-mesh test and the guard on 4.
  const test::SyntheticVolume f = smoothed("c_shape");
  REQUIRE(f.seeds_lps_mm.size() == 3);
  std::vector<SphereSeed> seeds;
  for (const Vec3& p : f.seeds_lps_mm) seeds.push_back({0, p});
  const DeformResult r = deform_across_threads(f, seeds, 1);
  REQUIRE(r.meshes.size() == 3);
  CHECK(r.iterations == 8);
  // The spheres grew: the loop really ran (not an early error path).
  for (const DeformedMesh& m : r.meshes) {
    double mean_r = 0;
    for (const Vec3& p : m.positions_lps_mm) mean_r += norm(p - f.seeds_lps_mm[static_cast<std::size_t>(m.seed_index)]);
    mean_r /= static_cast<double>(m.positions_lps_mm.size());
    CHECK(mean_r > m.initial_radius_mm);
  }
}

TEST_CASE("tsan deform: two organs pressed together, 1/2/4 threads, bit-identical contacts", "[tsan][deform]") {
  // Two seeds 18 mm apart in the sphere fixture's ball, as two organs: the meshes grow into each other at the
  // mid-plane, so the inter-mesh test makes vertices static and records contacts, and the guard sets vertices back,
  // on every thread count.
  const test::SyntheticVolume f = smoothed("sphere");
  const Vec3 c = f.seeds_lps_mm.front();
  DeformOptions o = tsan_options(1);
  o.sphere.radius_mm = 5.0;
  o.iteration.max_iterations = 14;
  const DeformResult r = deform_across_threads(f, {{0, c - Vec3{9, 0, 0}}, {1, c + Vec3{9, 0, 0}}}, 2, o);
  REQUIRE(r.meshes.size() == 2);
  CHECK(r.meshes[0].organ == 0);
  CHECK(r.meshes[1].organ == 1);
  std::int64_t newly_static = 0, guard_reverted = 0;
  for (const IterationRecord& rec : r.history) {
    newly_static += rec.newly_static;
    guard_reverted += rec.guard_reverted;
  }
  INFO("guard set back " << guard_reverted << " vertices");
  CHECK(newly_static > 0);                // measured: 388 over 14 iterations
  CHECK_FALSE(r.organ_contacts.empty());  // measured: 194 pairs
}

TEST_CASE("tsan deform: one sphere, inner workers on 1/2/4 threads, bit-identical", "[tsan][deform]") {
  // One mesh: all threads go to search_all and find_self_intersections inside step_mesh (inner_threads = threads).
  const test::SyntheticVolume f = smoothed("sphere");
  const DeformResult r = deform_across_threads(f, {{0, f.seeds_lps_mm.front()}}, 1);
  REQUIRE(r.meshes.size() == 1);
  CHECK(r.history.size() == static_cast<std::size_t>(r.iterations));
}

TEST_CASE("tsan deform: a cancel flag set from another thread stops the loop", "[tsan][deform]") {
  // A second thread sets the flag once deform has reported two iterations, while deform's workers run; deform polls
  // it (Progress::check_cancel) and throws Cancelled. The iteration count is out of reach and convergence is off, so
  // only the flag can end the call.
  const test::SyntheticVolume f = smoothed("sphere");
  DeformOptions o = tsan_options(2);
  o.iteration.max_iterations = 100000;
  o.iteration.convergence = ConvergenceMeasure::P99;
  o.iteration.convergence_mm = 1e-12;
  std::atomic<bool> cancel{false};
  std::atomic<int> reports{0};
  const Progress progress([&](double) { ++reports; }, &cancel);
  std::thread canceller([&] {
    while (reports.load() < 2) std::this_thread::yield();
    cancel = true;
  });
  CHECK_THROWS_AS(deform(f.volume, {{0, f.seeds_lps_mm.front()}}, 1, o, progress), Cancelled);
  canceller.join();
  CHECK(reports.load() >= 2);
  CHECK(reports.load() < 100000);
}
