// Peer baselines (region growing, level set, graph cut) on the synthetic fixtures: a clean ball, a faint boundary
// between touching balls, a gap in that boundary (region growing's known leak), bad input, and the exact resampling
// of a work-grid mask onto an anisotropic exam grid.
#include <catch2/catch.hpp>
#include <cmath>
#include <functional>
#include <string>

#include "pipeline/errors.h"
#include "stages/evaluate/baselines.h"
#include "stages/evaluate/metrics.h"
#include "support/synthetic_volumes.h"
#include "support/test_support.h"

namespace {

using namespace psm;
namespace sv = psm::test::synthetic;

struct Method {
  const char* name;
  std::function<Mask(const BaselineInput&)> run;
};

std::vector<Method> methods() {
  return {{"region_growing", [](const BaselineInput& in) { return region_growing_baseline(in); }},
          {"level_set", [](const BaselineInput& in) { return level_set_baseline(in); }},
          {"graph_cut", [](const BaselineInput& in) { return graph_cut_baseline(in); }}};
}

BaselineInput input_for(const test::SyntheticVolume& s) {
  BaselineInput in;
  in.work_volume = &s.volume;
  in.exam_grid = s.volume.grid;
  in.seeds_lps_mm = s.seeds_lps_mm;
  return in;
}

//! touching_balls: the first seed is the first ball's centre c1; the second ball's centre is c1 + (d, 0, 0).
struct TouchingGeometry {
  Vec3 c1, c2;
  double mid_x;
};
TouchingGeometry touching_geometry(const test::SyntheticVolume& s) {
  TouchingGeometry t;
  t.c1 = s.seeds_lps_mm.at(0);
  t.c2 = t.c1 + Vec3{sv::touching_distance_mm, 0, 0};
  t.mid_x = t.c1[0] + 0.5 * sv::touching_distance_mm;
  return t;
}

//! Voxels of the second ball clear of the slab (centre within r - 1 mm of c2 and beyond the slab by 1 mm).
Mask second_ball(const test::SyntheticVolume& s) {
  const TouchingGeometry t = touching_geometry(s);
  const Grid& g = s.volume.grid;
  Mask m(g, 0);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_lps({double(i), double(j), double(k)});
        if (norm(p - t.c2) <= sv::touching_radius_mm - 1 && p[0] > t.mid_x + 0.5 * sv::touching_slab_mm + 1)
          m.at(i, j, k) = 1;
      }
  return m;
}

//! Fraction of the non-zero voxels of `region` that are non-zero in `mask`.
double covered(const Mask& mask, const Mask& region) {
  std::int64_t in = 0, n = 0;
  for (std::size_t v = 0; v < region.voxels.size(); ++v)
    if (region.voxels[v]) {
      ++n;
      in += mask.voxels[v] != 0;
    }
  return n ? double(in) / double(n) : 0.0;
}

}  // namespace

TEST_CASE("each baseline segments a clean noisy ball", "[baselines]") {
  const test::SyntheticVolume s = test::make_synthetic_volume("sphere");
  const BaselineInput in = input_for(s);
  for (const Method& m : methods()) {
    INFO(m.name);
    const Mask out = m.run(in);
    REQUIRE(out.grid.size == s.truth.grid.size);
    const SegmentationMetrics r = compare_masks(out, s.truth);
    CAPTURE(r.dice, r.assd_mm, r.rvd_percent);
    CHECK(r.dice > 0.93);
    CHECK(r.assd_mm < 1.0);
    std::int64_t not_binary = 0;
    for (auto v : out.voxels) not_binary += v > 1;
    CHECK(not_binary == 0);
  }
}

TEST_CASE("graph cut respects a faint boundary between touching balls", "[baselines]") {
  const test::SyntheticVolume s = test::make_synthetic_volume("touching_balls");
  const Mask out = graph_cut_baseline(input_for(s));
  const SegmentationMetrics r = compare_masks(out, s.truth);
  const double leak = covered(out, second_ball(s));
  CAPTURE(r.dice, r.assd_mm, leak);
  CHECK(r.dice > 0.9);
  CHECK(leak < 0.02);
}

TEST_CASE("region growing leaks through a gap in a faint boundary", "[baselines]") {
  test::SyntheticVolume s = test::make_synthetic_volume("touching_balls");
  // Open a gap of radius 5 mm in the slab (the lens between the balls has radius sqrt(16^2 - 14^2) = 7.7 mm).
  const TouchingGeometry t = touching_geometry(s);
  const Grid& g = s.volume.grid;
  std::int64_t opened = 0;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_lps({double(i), double(j), double(k)});
        const double radial = std::hypot(p[1] - t.c1[1], p[2] - t.c1[2]);
        if (std::abs(p[0] - t.mid_x) <= 0.5 * sv::touching_slab_mm + 1 && radial <= 5.0) {
          s.volume.at(i, j, k) = sv::organ;
          ++opened;
        }
      }
  REQUIRE(opened > 100);
  const Mask ball2 = second_ball(s);

  const Mask grown = region_growing_baseline(input_for(s));
  const SegmentationMetrics r = compare_masks(grown, s.truth);
  const double leak = covered(grown, ball2);
  CAPTURE(r.dice, r.rvd_percent, leak);
  CHECK(leak > 0.9);            // the second ball is grown into through the gap
  CHECK(r.rvd_percent > 60.0);  // about twice the truth's volume
  CHECK(r.dice < 0.8);
}

TEST_CASE("region growing stops at an intact faint boundary", "[baselines]") {
  const test::SyntheticVolume s = test::make_synthetic_volume("touching_balls");
  const Mask grown = region_growing_baseline(input_for(s));
  const SegmentationMetrics r = compare_masks(grown, s.truth);
  const double leak = covered(grown, second_ball(s));
  CAPTURE(r.dice, leak);
  CHECK(leak < 0.02);
  CHECK(r.dice > 0.9);
}

TEST_CASE("baselines reject missing and misplaced seeds", "[baselines]") {
  const test::SyntheticVolume s = test::make_synthetic_volume("sphere");
  for (const Method& m : methods()) {
    INFO(m.name);
    BaselineInput none = input_for(s);
    none.seeds_lps_mm.clear();
    CHECK_THROWS_AS(m.run(none), InvalidInput);
    CHECK_THROWS_WITH(m.run(none), Catch::Contains("no seed") && Catch::Contains(m.name));

    BaselineInput outside = input_for(s);
    outside.seeds_lps_mm.push_back(s.volume.grid.index_to_lps({-3.0, 2.0, 2.0}));
    CHECK_THROWS_AS(m.run(outside), InvalidInput);
    CHECK_THROWS_WITH(m.run(outside), Catch::Contains("seed 1") && Catch::Contains("outside the work volume"));

    BaselineInput nan = input_for(s);
    nan.seeds_lps_mm[0][1] = std::nan("");
    CHECK_THROWS_AS(m.run(nan), InvalidInput);

    BaselineInput no_volume = input_for(s);
    no_volume.work_volume = nullptr;
    CHECK_THROWS_WITH(m.run(no_volume), Catch::Contains("no work volume"));
  }
  CHECK_THROWS_AS(level_set_baseline(input_for(s), {.threshold_sigmas = 0}), InvalidInput);
  CHECK_THROWS_AS(graph_cut_baseline(input_for(s), {.histogram_bins = 1}), InvalidInput);
  CHECK_THROWS_AS(region_growing_baseline(input_for(s), {.multiplier = -1}), InvalidInput);
}

TEST_CASE("work_mask_to_exam_grid is exact on a box from an isotropic to an anisotropic grid", "[baselines]") {
  Grid work;
  work.size = {40, 40, 40};
  work.spacing_mm = {1, 1, 1};
  work.origin_mm = {0, 0, 0};
  const Index3 lo{5, 7, 3}, hi{20, 30, 33};  // box of work voxels, i.e. [lo - 0.5, hi - 0.5) mm
  Mask m(work, 0);
  for (std::int64_t k = lo[2]; k < hi[2]; ++k)
    for (std::int64_t j = lo[1]; j < hi[1]; ++j)
      for (std::int64_t i = lo[0]; i < hi[0]; ++i) m.at(i, j, k) = 1;

  // Exam voxel centres never fall on a work voxel face (x = n + 0.5): x = -4.75 + 0.5 i, y = 0.3 + j, z = 1.2 + 3 k.
  // The exam grid reaches beyond the work grid on every axis.
  Grid exam;
  exam.size = {100, 45, 15};
  exam.spacing_mm = {0.5, 1.0, 3.0};
  exam.origin_mm = {-4.75, 0.3 - 2, 1.2 - 3};
  const Mask out = work_mask_to_exam_grid(m, exam);
  REQUIRE(out.grid.size == exam.size);
  std::int64_t expected_count = 0, mismatches = 0;
  for (std::int64_t k = 0; k < exam.size[2]; ++k)
    for (std::int64_t j = 0; j < exam.size[1]; ++j)
      for (std::int64_t i = 0; i < exam.size[0]; ++i) {
        const Vec3 p = exam.index_to_lps({double(i), double(j), double(k)});
        bool inside = true;
        for (int a = 0; a < 3; ++a) inside = inside && p[a] > lo[a] - 0.5 && p[a] < hi[a] - 0.5;
        expected_count += inside;
        mismatches += (out.at(i, j, k) != 0) != inside;
      }
  CHECK(mismatches == 0);
  CHECK(expected_count == 30 * 23 * 10);  // 15 mm / 0.5, 23 mm / 1, 30 mm / 3
  CHECK(test::count_set(out) == expected_count);

  SECTION("the identity grid copies the mask, a label included") {
    Mask labelled = m;
    labelled.at(10, 10, 10) = 7;
    const Mask same = work_mask_to_exam_grid(labelled, work);
    CHECK(same.voxels == labelled.voxels);
  }
  SECTION("a mask whose voxel count does not match its grid is rejected") {
    Mask bad = m;
    bad.voxels.pop_back();
    CHECK_THROWS_AS(work_mask_to_exam_grid(bad, exam), InvalidInput);
  }
}
