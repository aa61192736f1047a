// The deformation loop (stages/segment/deform.h) over the synthetic fixture family: convergence and accuracy against
// the analytic truth, the invariants after every iteration checked by CGAL independently of psmesh's own detectors
// (no self-intersection, no intersection between meshes), thread-count independence and multi-organ behaviour.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <limits>
#include <map>

#include "pipeline/errors.h"
#include "stages/evaluate/metrics.h"
#include "stages/preprocess/preprocess.h"
#include "stages/segment/deform.h"
#include "stages/segment/laplacian.h"
#include "stages/segment/rasterize.h"
#include "stages/segment/segment_stage.h"
#include "support/cgal_oracle.h"
#include "support/synthetic_volumes.h"
#include "support/test_support.h"

using namespace psm;

namespace {

//! The options the segment stage uses on an exam of unknown modality, with a smaller sphere for test speed.
DeformOptions test_options(int side = 16) {
  DeformOptions o;
  o.features = feature_options_for(FeatureProfile::Auto, Modality::Unknown, o.features);
  o.sphere.side = side;
  return o;
}

//! The fixture as the pipeline would see it: smoothed with the preprocess stage's default filter.
test::SyntheticVolume smoothed(const std::string& name) {
  test::SyntheticVolume f = test::make_synthetic_volume(name);
  smooth_anisotropic(f.volume, SmoothOptions{});
  return f;
}

std::vector<SphereSeed> seeds_of(const test::SyntheticVolume& f, std::int32_t organ = 0) {
  std::vector<SphereSeed> s;
  for (const Vec3& p : f.seeds_lps_mm) s.push_back({organ, p});
  return s;
}

Mask mask_of(const DeformResult& r, const Grid& grid, std::int32_t organ = 0) {
  std::vector<SurfaceMesh> closed;
  for (const DeformedMesh& m : r.meshes)
    if (m.organ == organ) closed.push_back({"", m.positions_lps_mm, r.sphere.triangles});
  return rasterize_meshes(closed, grid, {.labels = {}, .fill_rule = FillRule::NonZero, .threads = 0});
}

//! Observer checking the invariants with CGAL after every iteration; counts the checks and the violations.
struct InvariantChecker {
  const QuadSphere* sphere = nullptr;
  int iterations = 0, self_violations = 0, between_violations = 0;
  void operator()(const IterationRecord&, const std::vector<DeformedMesh>& meshes) {
    ++iterations;
    for (std::size_t a = 0; a < meshes.size(); ++a) {
      if (test::cgal_self_intersects(meshes[a].positions_lps_mm, sphere->triangles)) ++self_violations;
      for (std::size_t b = a + 1; b < meshes.size(); ++b)
        if (test::cgal_meshes_intersect(meshes[a].positions_lps_mm, sphere->triangles, meshes[b].positions_lps_mm,
                                        sphere->triangles))
          ++between_violations;
    }
  }
};

DeformResult run_checked(const test::SyntheticVolume& f, const DeformOptions& o, InvariantChecker& check,
                         const std::vector<SphereSeed>& seeds, int organs = 1) {
  static const QuadSphere cache16 = make_quad_sphere(16);
  const QuadSphere sphere = o.sphere.side == 16 ? cache16 : make_quad_sphere(o.sphere.side);
  check.sphere = &sphere;
  DeformResult r = deform(f.volume, seeds, organs, o, {}, std::ref(check));
  check.sphere = nullptr;
  return r;
}

}  // namespace

TEST_CASE("deform: every synthetic fixture converges, stays intersection-free and matches its truth",
          "[segment][deform]") {
  // Accuracy per fixture: Dice and ASSD (mm, 1 mm voxels) against the analytic truth. The sphere and ellipsoid carry
  // the issue's < 0.5 voxel surface-distance target; the others are harder shapes with looser bounds.
  struct Expect {
    double dice_min, assd_max_mm;
  };
  // Bounds a little below what was measured (README "Segmentation"), except sphere and ellipsoid which carry the
  // issue's target of a mean surface distance under half a voxel (0.5 mm here; measured about 0.1 mm).
  // vessels_cyst is the weak one: the mask creeps out along the partial-volume wall of the tube where it leaves the
  // ball (values near 100 there), MaxSD ~22 mm.
  const std::map<std::string, Expect> expect{
      {"sphere", {0.98, 0.5}},         {"ellipsoid", {0.98, 0.5}},  {"c_shape", {0.96, 0.5}},
      {"l_shape", {0.94, 0.6}},        {"touching_balls", {0.93, 1.5}}, {"protrusion", {0.96, 0.5}},
      {"border_cut", {0.98, 0.3}},     {"vessels_cyst", {0.92, 2.5}}};
  for (const std::string& name : test::synthetic_volume_names()) {
    DYNAMIC_SECTION(name) {
      const test::SyntheticVolume f = smoothed(name);
      InvariantChecker check;
      const DeformResult r = run_checked(f, test_options(), check, seeds_of(f));
      const SegmentationMetrics m = compare_masks(mask_of(r, f.truth.grid), f.truth);
      std::cout << "deform " << name << ": " << r.iterations << " iterations, converged " << r.converged << ", dice "
                << m.dice << ", ASSD " << m.assd_mm << " mm, max SD " << m.max_sd_mm << " mm, volume "
                << m.volume_test_ml << " / " << m.volume_reference_ml << " mL, " << r.wall_s << " s\n";
      CHECK(r.converged);
      CHECK(check.iterations == r.iterations);
      CHECK(check.self_violations == 0);
      CHECK(check.between_violations == 0);
      CHECK(m.dice >= expect.at(name).dice_min);
      CHECK(m.assd_mm <= expect.at(name).assd_max_mm);
    }
  }
}

TEST_CASE("deform: a fixture stored as a * I + b segments as I (intensities have no fixed units)",
          "[segment][deform]") {
  // MR intensities are arbitrary and exams come scaled and shifted. The automatic radii, the feature window and the
  // result must follow the intensities, not their units. Stored as 1000 + 0.01 x I (organ 1001, noise 0.05) the
  // automatic radius used a floor of 1e-3 of the median (1.0, 20 noise sigmas): every sphere took the largest radius,
  // and on MR03 the liver's Dice fell from 0.79 to 0.24. (1000 + 0.001 x I is beyond float: one step of the stored
  // values is 0.06 units of I, and the homogeneity test of a shell on the verge flips.)
  for (const std::string& name : test::synthetic_volume_names()) {
    DYNAMIC_SECTION(name) {
      const test::SyntheticVolume raw = test::make_synthetic_volume(name);
      const DeformResult ref = [&] {
        test::SyntheticVolume f = raw;
        smooth_anisotropic(f.volume, SmoothOptions{});
        return deform(f.volume, seeds_of(f), 1, test_options());
      }();
      const double ref_dice = compare_masks(mask_of(ref, raw.truth.grid), raw.truth).dice;
      for (const auto& [a, b] : std::vector<std::pair<double, double>>{{0.01, 1000.0}, {40.0, -2000.0}}) {
        INFO("scale " << a << ", offset " << b);
        Volume v = test::affine_intensities(raw.volume, a, b);
        smooth_anisotropic(v, SmoothOptions{});
        const DeformResult r = deform(v, seeds_of(raw), 1, test_options());
        REQUIRE(r.meshes.size() == ref.meshes.size());
        for (std::size_t m = 0; m < r.meshes.size(); ++m)
          CHECK(r.meshes[m].initial_radius_mm == Approx(ref.meshes[m].initial_radius_mm).epsilon(1e-9));
        const IntensityWindow w = r.feature_models[0].percentile, w0 = ref.feature_models[0].percentile;
        // Up to 4 float roundings of the stored values (about 1000: 6e-3 units of I at a = 0.01), and 1e-3 of the
        // width.
        const double stored_ulp = (std::abs(b) + std::abs(a) * 200.0) * std::numeric_limits<float>::epsilon() / a;
        const double tol = 1e-3 * (w0.hi - w0.lo) + 4.0 * stored_ulp;
        CHECK(std::abs((w.lo - b) / a - w0.lo) < tol);
        CHECK(std::abs((w.hi - b) / a - w0.hi) < tol);
        // The deformation amplifies float rounding (the guard's decisions), so the meshes are not bit-identical.
        const Mask mask = mask_of(r, raw.truth.grid);
        CHECK(compare_masks(mask, mask_of(ref, raw.truth.grid)).dice > 0.99);
        CHECK(compare_masks(mask, raw.truth).dice == Approx(ref_dice).margin(0.005));
      }
    }
  }
}

TEST_CASE("deform: touching objects of equal intensity do not leak across the faint boundary", "[segment][deform]") {
  const test::SyntheticVolume f = smoothed("touching_balls");
  InvariantChecker check;
  const DeformResult r = run_checked(f, test_options(), check, seeds_of(f));
  const Mask m = mask_of(r, f.truth.grid);
  // Voxels segmented beyond the separating mid-plane (the truth is the first ball up to it), in mL.
  std::int64_t leaked = 0, inside = 0;
  for (std::size_t i = 0; i < m.voxels.size(); ++i) {
    leaked += m.voxels[i] && !f.truth.voxels[i];
    inside += m.voxels[i] && f.truth.voxels[i];
  }
  CHECK(static_cast<double>(leaked) < 0.03 * static_cast<double>(inside));
}

TEST_CASE("deform: each convergence measure stops at the first window of still iterations", "[segment][deform]") {
  // Two organs (a ball each of touching_balls), so the volume measure is the larger of two organs' changes. The
  // volumes are recomputed here from every iteration's meshes (rasterize.h's enclosed_volume_mm3), not taken from
  // psmesh's records.
  test::SyntheticVolume f = smoothed("touching_balls");
  const Vec3 a = f.seeds_lps_mm.front();
  const Vec3 b = a + Vec3{test::synthetic::touching_distance_mm, 0, 0};
  const QuadSphere sphere = make_quad_sphere(16);
  for (const ConvergenceMeasure measure : {ConvergenceMeasure::Volume, ConvergenceMeasure::Mean, ConvergenceMeasure::P99}) {
    DYNAMIC_SECTION(convergence_measure_name(measure)) {
      DeformOptions o = test_options();
      o.iteration.convergence = measure;
      std::vector<std::array<double, 2>> organ_volumes;  // per iteration, mm^3
      const DeformResult r = deform(f.volume, {{0, a}, {1, b}}, 2, o, {},
                                    [&](const IterationRecord&, const std::vector<DeformedMesh>& meshes) {
                                      std::array<double, 2> v{0, 0};
                                      for (const DeformedMesh& m : meshes)
                                        v[static_cast<std::size_t>(m.organ)] +=
                                            enclosed_volume_mm3({"", m.positions_lps_mm, sphere.triangles});
                                      organ_volumes.push_back(v);
                                    });
      REQUIRE(r.converged);
      CHECK(r.convergence_measure == measure);
      const double voxel = f.volume.grid.min_spacing_mm();
      CHECK(r.convergence_threshold == Approx(measure == ConvergenceMeasure::Volume ? 0.005
                                              : measure == ConvergenceMeasure::Mean ? 0.02 * voxel
                                                                                    : 0.05 * voxel));
      REQUIRE(r.history.size() == organ_volumes.size());
      const int w = o.iteration.convergence_window;
      REQUIRE(r.iterations >= w);
      // the records' volumes match the meshes'
      for (std::size_t k = 0; k < r.history.size(); ++k) {
        CHECK(r.history[k].volume_ml == Approx((organ_volumes[k][0] + organ_volumes[k][1]) / 1000.0).epsilon(1e-9));
        if (k == 0) continue;
        double change = 0.0;
        for (std::size_t organ = 0; organ < 2; ++organ)
          change = std::max(change, std::abs(organ_volumes[k][organ] - organ_volumes[k - 1][organ]) /
                                        organ_volumes[k][organ]);
        CHECK(r.history[k].volume_change_rel == Approx(change).margin(1e-12));
      }
      // still = the measure below the threshold; the last w iterations are still and no earlier window was
      auto still = [&](std::size_t k) { return convergence_value(r.history[k], measure) < r.convergence_threshold; };
      for (std::size_t k = r.history.size() - static_cast<std::size_t>(w); k < r.history.size(); ++k) CHECK(still(k));
      for (std::size_t end = static_cast<std::size_t>(w) - 1; end + 1 < r.history.size(); ++end) {
        bool all = true;
        for (std::size_t k = end + 1 - static_cast<std::size_t>(w); k <= end; ++k) all = all && still(k);
        CHECK_FALSE(all);
      }
    }
  }
}

TEST_CASE("deform: results are bit-identical for any thread count", "[segment][deform]") {
  const test::SyntheticVolume f = smoothed("l_shape");
  DeformOptions o = test_options();
  o.iteration.max_iterations = 12;
  o.iteration.threads = 1;
  const DeformResult one = deform(f.volume, seeds_of(f), 1, o);
  o.iteration.threads = 2;
  const DeformResult two = deform(f.volume, seeds_of(f), 1, o);
  o.iteration.threads = 5;
  const DeformResult five = deform(f.volume, seeds_of(f), 1, o);
  REQUIRE(one.meshes.size() == two.meshes.size());
  for (std::size_t m = 0; m < one.meshes.size(); ++m) {
    CHECK(one.meshes[m].positions_lps_mm == two.meshes[m].positions_lps_mm);
    CHECK(one.meshes[m].positions_lps_mm == five.meshes[m].positions_lps_mm);
    CHECK(one.meshes[m].labels == two.meshes[m].labels);
  }
  CHECK(one.iterations == two.iterations);
}

TEST_CASE("deform: two organs touching stay separate and record their contact", "[segment][deform]") {
  // touching_balls with a seed in each ball, as two organs: neither mesh may cross the other, and the contact along
  // the faint slab is recorded as static vertex pairs between organs.
  test::SyntheticVolume f = smoothed("touching_balls");
  const Vec3 a = f.seeds_lps_mm.front();
  const Vec3 b = a + Vec3{test::synthetic::touching_distance_mm, 0, 0};
  InvariantChecker check;
  const DeformResult r = run_checked(f, test_options(), check, {{0, a}, {1, b}}, 2);
  CHECK(check.self_violations == 0);
  CHECK(check.between_violations == 0);
  REQUIRE(r.meshes.size() == 2);
  CHECK(r.meshes[0].organ == 0);
  CHECK(r.meshes[1].organ == 1);
  const SegmentationMetrics m0 = compare_masks(mask_of(r, f.truth.grid, 0), f.truth);
  CHECK(m0.dice >= 0.93);
  // The second organ fills the other ball: about as large as the first.
  const Mask second = mask_of(r, f.truth.grid, 1);
  const auto n1 = std::count_if(second.voxels.begin(), second.voxels.end(), [](std::uint8_t v) { return v != 0; });
  CHECK(static_cast<double>(n1) > 0.8 * static_cast<double>(m0.reference_voxels));
}

TEST_CASE("deform: errors name the offending seed or option", "[segment][deform]") {
  const test::SyntheticVolume f = test::make_synthetic_volume("sphere");
  DeformOptions o = test_options();
  CHECK_THROWS_AS(deform(f.volume, {}, 1, o), InvalidSeeds);
  CHECK_THROWS_WITH(deform(f.volume, {{0, {1e4, 0, 0}}}, 1, o), Catch::Contains("outside the volume"));
  CHECK_THROWS_WITH(deform(f.volume, {{0, f.seeds_lps_mm[0]}, {0, f.seeds_lps_mm[0] + Vec3{0.1, 0, 0}}}, 1, o),
                    Catch::Contains("apart"));
  CHECK_THROWS_AS(deform(f.volume, {{2, f.seeds_lps_mm[0]}}, 1, o), InvalidInput);
  o.iteration.alpha = 0.0;
  CHECK_THROWS_WITH(deform(f.volume, seeds_of(f), 1, o), Catch::Contains("alpha"));
  o.iteration.alpha = 0.5;
  o.iteration.guard_freeze_after = -1;
  CHECK_THROWS_WITH(deform(f.volume, seeds_of(f), 1, o), Catch::Contains("guard_freeze_after"));
  o.iteration.guard_freeze_after = 3;
  o.iteration.tangential_relaxation = 1.5;
  CHECK_THROWS_WITH(deform(f.volume, seeds_of(f), 1, o), Catch::Contains("tangential_relaxation"));
  o.iteration.tangential_relaxation = 0.0;
  o.iteration.laplacian_damping = -0.1;
  CHECK_THROWS_WITH(deform(f.volume, seeds_of(f), 1, o), Catch::Contains("laplacian_damping"));
}

TEST_CASE("deform: Laplacian damping lets the meshes smooth out, intersection-free", "[segment][deform]") {
  // The Laplacian rows aim at (1 - damping) times the current coordinates, so what the prior keeps of the mesh's
  // wrinkles fades: the final meshes' Laplacian energy sum |delta_i|^2 falls, on one seed per fixture, and every
  // iteration stays free of intersections (CGAL oracle).
  for (const std::string name : {"l_shape", "vessels_cyst", "protrusion"}) {
    const test::SyntheticVolume f = smoothed(name);
    auto energy = [&](double damping) {
      DeformOptions o = test_options();
      o.iteration.laplacian_damping = damping;
      InvariantChecker check;
      const DeformResult r = run_checked(f, o, check, {{0, f.seeds_lps_mm.front()}});
      CHECK(check.self_violations == 0);
      double e = 0.0;
      for (const Vec3& d : laplacian_coordinates(r.sphere.neighbours, r.meshes.front().positions_lps_mm))
        e += dot(d, d);
      return e;
    };
    const double kept = energy(0.0), damped = energy(0.5);
    std::cout << "deform " << name << ": Laplacian energy " << kept << " mm^2 undamped, " << damped
              << " with damping 0.5\n";
    CHECK(damped < kept);
  }
}

TEST_CASE("deform: vertex normals of a quad-sphere point outward", "[segment][deform]") {
  const QuadSphere s = make_quad_sphere(8);
  const auto P = place_sphere(s, {10, -5, 3}, 7.0);
  const auto N = vertex_normals(s, P);
  for (std::size_t i = 0; i < P.size(); ++i) {
    CHECK(std::abs(norm(N[i]) - 1.0) < 1e-12);
    CHECK(dot(N[i], s.unit_positions[i]) > 0.99);
  }
}

TEST_CASE("deform: feature ablation on the synthetic fixtures (prints)", "[deform_explore][.bench]") {
  struct Variant {
    const char* name;
    std::function<void(DeformOptions&)> set;
  };
  const std::vector<Variant> variants{
      {"thesis window", [](DeformOptions& o) {
         o.features = feature_options_for(FeatureProfile::Thesis, Modality::Unknown, o.features);
         o.search.skip_bright_mm = o.search.persist_voxels = o.search.edge_refine_voxels = 0;
         o.search.step_edge_sigmas = 0;
         o.iteration.inflate_solitary = false;
       }},
      {"defaults", [](DeformOptions&) {}},
      {"no step edge", [](DeformOptions& o) { o.search.step_edge_sigmas = 0; }},
      {"step edge 2.5", [](DeformOptions& o) { o.search.step_edge_sigmas = 2.5; }},
      {"guard static never", [](DeformOptions& o) { o.iteration.guard_static_after = 0; }},
      {"guard static at once", [](DeformOptions& o) { o.iteration.guard_static_after = 1; }},
      {"percentile m0", [](DeformOptions& o) { o.features.percentile_margin_rel = 0.0; }},
      {"percentile m0.1", [](DeformOptions& o) { o.features.percentile_margin_rel = 0.1; }},
      {"percentile m0.25", [](DeformOptions& o) { o.features.percentile_margin_rel = 0.25; }},
      {"percentile m0.5", [](DeformOptions& o) { o.features.percentile_margin_rel = 0.5; }},
      {"percentile m0.25 no persist", [](DeformOptions& o) { o.features.percentile_margin_rel = 0.25; o.search.persist_voxels = 0; }},
      {"percentile m0.25 no edge refine", [](DeformOptions& o) { o.features.percentile_margin_rel = 0.25; o.search.edge_refine_voxels = 0; }},
      {"percentile m0.25 + gradient", [](DeformOptions& o) { o.features.percentile_margin_rel = 0.25; o.features.gradient = true; }},
  };
  const char* env = std::getenv("PSMESH_FIXTURES");
  std::vector<std::string> names = env ? std::vector<std::string>{env} : std::vector<std::string>{"sphere", "ellipsoid", "protrusion", "touching_balls"};
  for (const auto& name : names) {
    const test::SyntheticVolume f = smoothed(name);
    for (const Variant& v : variants) {
      DeformOptions o = test_options();
      v.set(o);
      const DeformResult r = deform(f.volume, seeds_of(f), 1, o);
      const SegmentationMetrics m = compare_masks(mask_of(r, f.truth.grid), f.truth);
      std::cout << name << " / " << v.name << ": it " << r.iterations << " conv " << r.converged << " dice " << m.dice
                << " assd " << m.assd_mm << " vol " << m.volume_test_ml << "/" << m.volume_reference_ml << " radius "
                << r.meshes[0].initial_radius_mm << " final " << r.history.back().labels.free << "/"
                << r.history.back().labels.solitary << "/" << r.history.back().labels.mesh_intersecting << "/"
                << r.history.back().labels.flipping << " " << describe(r.feature_models[0]) << "\n";
    }
  }
}

TEST_CASE("deform: vertices the guard keeps setting back for their own mesh freeze, reported mesh-intersecting",
          "[segment][deform]") {
  // One mesh per run (each fixture's first seed): it has no other mesh, so nothing may be static, and whatever the
  // guard sets back is for a pair within the mesh. guard_freeze_after 1 freezes at the first set-back. Of these
  // fixtures only vessels_cyst (the mesh closing around the cyst) has such pairs.
  std::int64_t frozen_total = 0;
  for (const std::string name : {"c_shape", "l_shape", "vessels_cyst", "protrusion"}) {
    const test::SyntheticVolume f = smoothed(name);
    DeformOptions o = test_options();
    o.iteration.guard_freeze_after = 1;
    InvariantChecker check;
    const DeformResult r = run_checked(f, o, check, {{0, f.seeds_lps_mm.front()}});
    CHECK(check.self_violations == 0);
    std::int64_t frozen = 0, reverted = 0;
    for (const IterationRecord& rec : r.history) {
      frozen += rec.guard_frozen;
      reverted += rec.guard_reverted;
      CHECK(rec.labels.fixed == 0);
    }
    INFO(name << ": frozen " << frozen << ", reverted " << reverted);
    CHECK(frozen <= reverted);
    const auto& labels = r.meshes.front().labels;
    CHECK(std::count(labels.begin(), labels.end(), VertexLabel::Static) == 0);
    CHECK(std::count(labels.begin(), labels.end(), VertexLabel::MeshIntersecting) >= frozen);
    frozen_total += frozen;
    o.iteration.guard_freeze_after = 0;
    for (const IterationRecord& rec : deform(f.volume, {{0, f.seeds_lps_mm.front()}}, 1, o).history)
      CHECK(rec.guard_frozen == 0);
  }
  CHECK(frozen_total > 0);
}
