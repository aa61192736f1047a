// Evaluation metrics (SLIVER07): overlap and surface distances against hand-computed values, the exact distance
// transform against brute force, grid checks, empty masks, thread independence and the challenge scores.
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>
#include <iostream>
#include <limits>
#include <random>
#include <vector>

#include "pipeline/errors.h"
#include "stages/evaluate/metrics.h"

namespace {

using namespace psm;
constexpr double kInf = std::numeric_limits<double>::infinity();

Grid make_grid(Index3 size, Vec3 spacing, Vec3 origin = {-12.5, 30.25, -140.0}) {
  Grid g;
  g.size = size;
  g.spacing_mm = spacing;
  g.origin_mm = origin;
  return g;
}

//! Voxels with lo <= (i, j, k) < hi set to `label`.
Mask box_mask(const Grid& g, Index3 lo, Index3 hi, std::uint8_t label = 1) {
  Mask m(g, 0);
  for (std::int64_t k = lo[2]; k < hi[2]; ++k)
    for (std::int64_t j = lo[1]; j < hi[1]; ++j)
      for (std::int64_t i = lo[0]; i < hi[0]; ++i) m.at(i, j, k) = label;
  return m;
}

//! Voxels whose centre lies within radius_mm of the LPS point centre.
Mask ball_mask(const Grid& g, const Vec3& centre, double radius_mm) {
  Mask m(g, 0);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_lps({double(i), double(j), double(k)});
        if (norm(p - centre) <= radius_mm) m.at(i, j, k) = 1;
      }
  return m;
}

Mask random_mask(const Grid& g, std::uint32_t seed, double density) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Mask m(g, 0);
  for (auto& v : m.voxels) v = u(rng) < density ? 1 : 0;
  return m;
}

//! Independent reference: surface voxel centres (mm, in index axes times spacing) by the SLIVER07 rule.
std::vector<Vec3> brute_surface(const Mask& m) {
  const Grid& g = m.grid;
  std::vector<Vec3> out;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        if (!m.at(i, j, k)) continue;
        bool surface = false;
        for (std::int64_t dk = -1; dk <= 1; ++dk)
          for (std::int64_t dj = -1; dj <= 1; ++dj)
            for (std::int64_t di = -1; di <= 1; ++di) {
              const std::int64_t a = i + di, b = j + dj, c = k + dk;
              if (a < 0 || b < 0 || c < 0 || a >= g.size[0] || b >= g.size[1] || c >= g.size[2] || !m.at(a, b, c))
                surface = true;
            }
        if (surface) out.push_back({i * g.spacing_mm[0], j * g.spacing_mm[1], k * g.spacing_mm[2]});
      }
  return out;
}

struct BruteDistances {
  double assd, rmssd, max;
};

BruteDistances brute_distances(const Mask& a, const Mask& b) {
  const std::vector<Vec3> sa = brute_surface(a), sb = brute_surface(b);
  double sum = 0, sum2 = 0, mx = 0;
  auto one_way = [&](const std::vector<Vec3>& from, const std::vector<Vec3>& to) {
    for (const Vec3& p : from) {
      double best = kInf;
      for (const Vec3& q : to) best = std::min(best, dot(p - q, p - q));
      sum += std::sqrt(best);
      sum2 += best;
      mx = std::max(mx, std::sqrt(best));
    }
  };
  one_way(sa, sb);
  one_way(sb, sa);
  const double n = static_cast<double>(sa.size() + sb.size());
  return {sum / n, std::sqrt(sum2 / n), mx};
}

void require_identical(const SegmentationMetrics& x, const SegmentationMetrics& y) {
  REQUIRE(std::memcmp(&x, &y, sizeof(SegmentationMetrics)) == 0);  // bitwise: doubles and counts, no padding
}

}  // namespace

TEST_CASE("metrics: identical masks", "[evaluate]") {
  const Grid g = make_grid({20, 18, 12}, {0.8, 0.8, 2.5});
  const Mask m = ball_mask(g, g.index_to_lps({9.3, 8.6, 5.8}), 6.0);
  const SegmentationMetrics r = compare_masks(m, m);
  CHECK(r.dice == 1.0);
  CHECK(r.jaccard == 1.0);
  CHECK(r.voe_percent == 0.0);
  CHECK(r.rvd_percent == 0.0);
  CHECK(r.assd_mm == 0.0);
  CHECK(r.rmssd_mm == 0.0);
  CHECK(r.max_sd_mm == 0.0);
  CHECK(r.test_voxels == r.reference_voxels);
  CHECK(r.test_voxels > 100);
  CHECK(r.volume_test_ml == Approx(r.test_voxels * 0.8 * 0.8 * 2.5 / 1000.0));
  CHECK(r.volume_reference_ml == r.volume_test_ml);
  const Sliver07Scores s = sliver07_scores(r);
  CHECK(s.voe == 100.0);
  CHECK(s.rvd == 100.0);
  CHECK(s.assd == 100.0);
  CHECK(s.rmssd == 100.0);
  CHECK(s.max_sd == 100.0);
  CHECK(s.total == 100.0);
}

TEST_CASE("metrics: surface voxels are object voxels with a background 26-neighbour or on the border", "[evaluate]") {
  const Grid g = make_grid({10, 10, 10}, {1, 1, 1});
  const Mask cube = box_mask(g, {2, 2, 2}, {8, 8, 8});
  std::int64_t n = 0;
  for (auto v : surface_voxels(cube).voxels) n += v;
  CHECK(n == 6 * 6 * 6 - 4 * 4 * 4);  // 152
  // A mask filling the grid: only the border layer is surface.
  const Grid small = make_grid({3, 4, 5}, {1, 2, 3});
  const Mask full(small, 1);
  const Mask s = surface_voxels(full);
  n = 0;
  for (auto v : s.voxels) n += v;
  CHECK(n == 3 * 4 * 5 - 1 * 2 * 3);
  CHECK(s.at(1, 1, 1) == 0);
  CHECK(s.at(1, 2, 3) == 0);
  CHECK(s.at(0, 1, 1) == 1);
  // Any of the 26 neighbours counts: an edge-only or a corner-only background neighbour makes a surface voxel.
  Mask plus = box_mask(g, {1, 1, 1}, {7, 7, 7});
  plus.at(5, 5, 3) = 0;  // (4, 4, 3) now has background only at an edge (diagonal) neighbour
  CHECK(surface_voxels(plus).at(4, 4, 3) == 1);
  CHECK(surface_voxels(plus).at(4, 5, 3) == 1);
  CHECK(surface_voxels(plus).at(3, 3, 3) == 0);
  Mask corner = box_mask(g, {1, 1, 1}, {7, 7, 7});
  corner.at(4, 4, 4) = 0;  // (3, 3, 3) has background only at its corner neighbour
  CHECK(surface_voxels(corner).at(3, 3, 3) == 1);
  CHECK(surface_voxels(corner).at(2, 2, 2) == 0);
}

TEST_CASE("metrics: cube shifted by one voxel, anisotropic spacing, by hand", "[evaluate]") {
  // 6^3 cube at [2, 8)^3, spacing (0.5, 1.2, 2.0) mm; each cube has 6^3 - 4^3 = 152 surface voxels, the two overlap
  // in 5 x 6 x 6 = 180 voxels: dice 360/432 = 5/6, jaccard 180/252 = 5/7.
  const Grid g = make_grid({12, 12, 12}, {0.5, 1.2, 2.0});
  const Mask a = box_mask(g, {2, 2, 2}, {8, 8, 8});

  SECTION("shift along i (0.5 mm, the finest axis)") {
    // A -> B: A's i = 2 face (36 voxels) is 0.5 mm from B's i = 3 face; the 4 x 4 interior of A's i = 7 face is
    // 0.5 mm from B's i = 8 face (B's side surfaces are >= 1.2 mm away); every other A surface voxel also lies on B's
    // surface (0). B -> A is the mirror image. 104 of 304 surface voxels at 0.5 mm.
    const Mask b = box_mask(g, {3, 2, 2}, {9, 8, 8});
    const SegmentationMetrics r = compare_masks(a, b);
    CHECK(r.test_surface_voxels == 152);
    CHECK(r.reference_surface_voxels == 152);
    CHECK(r.dice == Approx(5.0 / 6.0));
    CHECK(r.jaccard == Approx(5.0 / 7.0));
    CHECK(r.voe_percent == Approx(100.0 * 2.0 / 7.0));
    CHECK(r.rvd_percent == 0.0);
    CHECK(r.assd_mm == Approx(104 * 0.5 / 304.0));
    CHECK(r.rmssd_mm == Approx(std::sqrt(104 * 0.25 / 304.0)));
    CHECK(r.max_sd_mm == Approx(0.5));
  }
  SECTION("shift along k (2.0 mm, the coarsest axis): in-plane neighbours are nearer than the shift") {
    // A -> B: A's k = 2 face (36) is 2.0 mm from B's k = 3 face. The 4 x 4 interior of A's k = 7 face lies inside B;
    // its nearest B surface voxel is on B's i side walls, 0.5 (i - 2) or 0.5 (7 - i) mm away (i = 3, 6: 0.5 mm; i = 4,
    // 5: 1.0 mm; the j walls are >= 1.2 mm, B's top face 2.0 mm): 8 voxels at 0.5 and 8 at 1.0. B -> A the same.
    // Sum 2 (36 * 2 + 8 * 0.5 + 8 * 1) = 168, sum of squares 2 (36 * 4 + 8 * 0.25 + 8 * 1) = 308, over 304.
    const Mask b = box_mask(g, {2, 2, 3}, {8, 8, 9});
    const SegmentationMetrics r = compare_masks(a, b);
    CHECK(r.dice == Approx(5.0 / 6.0));
    CHECK(r.assd_mm == Approx(168.0 / 304.0));
    CHECK(r.rmssd_mm == Approx(std::sqrt(308.0 / 304.0)));
    CHECK(r.max_sd_mm == Approx(2.0));
    // test and reference swapped: symmetric distances and overlap, RVD still 0
    const SegmentationMetrics s = compare_masks(b, a);
    CHECK(s.assd_mm == Approx(r.assd_mm));
    CHECK(s.max_sd_mm == Approx(r.max_sd_mm));
    CHECK(s.dice == Approx(r.dice));
  }
  SECTION("volume difference: a 6 x 6 x 7 test against the 6^3 reference") {
    const Mask b = box_mask(g, {2, 2, 2}, {8, 8, 9});
    const SegmentationMetrics r = compare_masks(b, a);
    CHECK(r.rvd_percent == Approx(100.0 * (252 - 216) / 216.0));
    CHECK(compare_masks(a, b).rvd_percent == Approx(100.0 * (216 - 252) / 252.0));
    CHECK(r.volume_test_ml == Approx(252 * 0.5 * 1.2 * 2.0 / 1000.0));
    CHECK(r.volume_reference_ml == Approx(216 * 0.5 * 1.2 * 2.0 / 1000.0));
  }
}

TEST_CASE("metrics: concentric balls of radii r and r + 2 voxels", "[evaluate]") {
  // A surface voxel has a background voxel among its 26 neighbours, so the inner ball's surface voxels have centres at
  // radii in about (r - sqrt 3, r] and the outer ball's in (r + 2 - sqrt 3, r + 2]: two shells up to sqrt 3 voxels
  // thick whose mean radii differ by 2 voxels. The outer shell's inner layer lies within ~0.3-1 voxel of the inner
  // shell's outer layer and its outer layer ~2 voxels beyond it, so the mean nearest distance is well below 2 voxels;
  // the largest is at most 3 voxels (a voxel of either shell to the nearest of the other, along the radius).
  // Measured at r = 4, 6, 8, 12, 16, 24 (centre off the voxel grid): ASSD 1.59 .. 1.64 voxels, MaxSD sqrt 6 = 2.45
  // voxels every time; hence ASSD in [1.5, 1.75] voxels and MaxSD in [2, 3] voxels.
  const double h = 0.8;
  for (double r : {4.0, 6.0, 8.0, 12.0, 16.0, 24.0}) {
    const std::int64_t n = static_cast<std::int64_t>(2 * r + 10);
    const Grid g = make_grid({n, n, n}, {h, h, h});
    const Vec3 c = g.index_to_lps({0.5 * double(n - 1) + 0.31, 0.5 * double(n - 1) - 0.17, 0.5 * double(n - 1) + 0.07});
    const Mask inner = ball_mask(g, c, r * h), outer = ball_mask(g, c, (r + 2) * h);
    const SegmentationMetrics m = compare_masks(inner, outer);
    INFO("r = " << r << " voxels: ASSD " << m.assd_mm / h << ", RMSSD " << m.rmssd_mm / h << ", MaxSD "
                << m.max_sd_mm / h << " voxels");
    CHECK(m.assd_mm >= 1.5 * h);
    CHECK(m.assd_mm <= 1.75 * h);
    CHECK(m.rmssd_mm >= m.assd_mm);
    CHECK(m.max_sd_mm <= 3.0 * h + 1e-9);
    CHECK(m.max_sd_mm >= 2.0 * h);
    CHECK(m.rvd_percent < 0);
    CHECK(m.rvd_percent == Approx(100.0 * (std::pow(r / (r + 2), 3) - 1)).epsilon(0.1));
  }
}

TEST_CASE("metrics: exact distance transform equals brute force", "[evaluate]") {
  const std::vector<std::pair<Index3, Vec3>> shapes = {{{9, 7, 5}, {0.7, 1.3, 2.1}},
                                                       {{13, 4, 11}, {2.5, 0.6, 0.9}},
                                                       {{1, 6, 8}, {1.0, 0.55, 3.0}},
                                                       {{17, 1, 1}, {0.3, 1.0, 1.0}},
                                                       {{6, 6, 6}, {1.0, 1.0, 1.0}}};
  for (std::uint32_t seed = 1; seed <= 6; ++seed)
    for (const auto& [size, spacing] : shapes) {
      const double density = seed % 3 == 0 ? 0.02 : (seed % 3 == 1 ? 0.1 : 0.4);
      const Mask sites = random_mask(make_grid(size, spacing), seed * 7919u, density);
      const Image<double> d = squared_distance_transform_mm2(sites, static_cast<int>(seed % 3));
      const Grid& g = sites.grid;
      bool any = false;
      for (auto v : sites.voxels) any = any || v;
      for (std::int64_t k = 0; k < g.size[2]; ++k)
        for (std::int64_t j = 0; j < g.size[1]; ++j)
          for (std::int64_t i = 0; i < g.size[0]; ++i) {
            double best = kInf;
            for (std::int64_t c = 0; c < g.size[2]; ++c)
              for (std::int64_t b = 0; b < g.size[1]; ++b)
                for (std::int64_t a = 0; a < g.size[0]; ++a)
                  if (sites.at(a, b, c)) {
                    const double x = (i - a) * spacing[0], y = (j - b) * spacing[1], z = (k - c) * spacing[2];
                    best = std::min(best, x * x + y * y + z * z);
                  }
            const double got = d.at(i, j, k);
            if (!any) {
              REQUIRE(got == kInf);
            } else {
              INFO("seed " << seed << " size " << g.size[0] << "x" << g.size[1] << "x" << g.size[2] << " at " << i
                           << "," << j << "," << k);
              REQUIRE(std::abs(got - best) <= 1e-9 * std::max(1.0, best));
            }
          }
    }
  // No site at all: +inf everywhere.
  const Image<double> none = squared_distance_transform_mm2(Mask(make_grid({4, 3, 2}, {1, 1, 1}), 0));
  for (double v : none.voxels) CHECK(v == kInf);
}

TEST_CASE("metrics: surface distances equal brute force on random masks", "[evaluate]") {
  for (std::uint32_t seed = 1; seed <= 5; ++seed) {
    const Grid g = make_grid({11, 9, 7}, {0.7, 1.3, 2.1});
    // Random masks with holes, islands and border contact; the second is a perturbed copy of the first.
    const Mask a = random_mask(g, seed, 0.55);
    Mask b = random_mask(g, seed + 100, 0.55);
    for (std::size_t v = 0; v < b.voxels.size(); v += 3) b.voxels[v] = a.voxels[v];
    const SegmentationMetrics m = compare_masks(a, b, {.threads = static_cast<int>(seed % 3)});
    const BruteDistances ref = brute_distances(a, b);
    INFO("seed " << seed);
    CHECK(m.assd_mm == Approx(ref.assd).epsilon(1e-12));
    CHECK(m.rmssd_mm == Approx(ref.rmssd).epsilon(1e-12));
    CHECK(m.max_sd_mm == Approx(ref.max).epsilon(1e-12));
  }
  // Separated objects in opposite corners: the bounding box of both surfaces spans the grid.
  const Grid g = make_grid({14, 10, 6}, {0.9, 1.1, 2.7});
  const Mask a = box_mask(g, {0, 0, 0}, {3, 2, 2}), b = box_mask(g, {11, 7, 4}, {14, 10, 6});
  const BruteDistances ref = brute_distances(a, b);
  const SegmentationMetrics m = compare_masks(a, b);
  CHECK(m.dice == 0.0);
  CHECK(m.voe_percent == 100.0);
  CHECK(m.assd_mm == Approx(ref.assd).epsilon(1e-12));
  CHECK(m.max_sd_mm == Approx(ref.max).epsilon(1e-12));
}

TEST_CASE("metrics: label selection", "[evaluate]") {
  const Grid g = make_grid({12, 12, 12}, {1, 1, 1});
  Mask multi = box_mask(g, {2, 2, 2}, {8, 8, 8}, 2);
  for (std::int64_t i = 0; i < 12; ++i) multi.at(i, 10, 10) = 1;  // another organ, label 1
  const Mask binary = box_mask(g, {2, 2, 2}, {8, 8, 8});
  const SegmentationMetrics r = compare_masks(multi, binary, {.test_label = 2});
  CHECK(r.dice == 1.0);
  CHECK(r.max_sd_mm == 0.0);
  CHECK(compare_masks(multi, binary).dice < 1.0);  // label 0 = any non-zero takes the label-1 row too
  const SegmentationMetrics none = compare_masks(multi, binary, {.test_label = 3});
  CHECK(none.test_voxels == 0);
  CHECK_THROWS_AS(compare_masks(multi, binary, {.test_label = 256}), InvalidInput);
  CHECK_THROWS_AS(compare_masks(multi, binary, {.reference_label = -1}), InvalidInput);
  CHECK_THROWS_AS(compare_masks(multi, binary, {.threads = -1}), InvalidInput);
}

TEST_CASE("metrics: grids must match", "[evaluate]") {
  const Grid g = make_grid({8, 8, 8}, {0.7, 0.7, 2.0});
  const Mask a = box_mask(g, {2, 2, 2}, {5, 5, 5});
  auto expect = [&](Grid other, const std::string& word) {
    Mask b(other, 0);
    CHECK_THROWS_WITH(compare_masks(a, b), Catch::Contains(word));
    CHECK_THROWS_AS(compare_masks(a, b), InvalidInput);
  };
  Grid s = g;
  s.size[1] = 9;
  expect(s, "size");
  Grid sp = g;
  sp.spacing_mm[2] += 1e-5;
  expect(sp, "spacing");
  Grid o = g;
  o.origin_mm[0] -= 0.5;
  expect(o, "origin");
  Grid d = g;
  d.direction = {{{0, 1, 0}, {1, 0, 0}, {0, 0, 1}}};
  expect(d, "direction");
  // within the 1e-6 tolerance: accepted
  Grid near = g;
  near.spacing_mm[0] += 4e-7;
  near.origin_mm[2] -= 4e-7;
  near.direction[0][0] -= 1e-7;
  CHECK(compare_masks(a, box_mask(near, {2, 2, 2}, {5, 5, 5})).dice == 1.0);
  // Far from the scanner's origin, a grid read back from a NIfTI header (float32) against the same grid in double:
  // accepted. The same offset near the origin, and 1e-5 mm of spacing, are not.
  Grid far = g;
  far.origin_mm = {-56.295037241, -96.631633093, -200.000001};
  Grid far32 = far;
  for (double& x : far32.origin_mm) x = static_cast<double>(static_cast<float>(x));
  REQUIRE(far32.origin_mm[1] != far.origin_mm[1]);
  CHECK(compare_masks(box_mask(far, {2, 2, 2}, {5, 5, 5}), box_mask(far32, {2, 2, 2}, {5, 5, 5})).dice == 1.0);
  Grid centred = g, shifted = g;
  centred.origin_mm = {0.0, 0.0, 0.0};
  shifted.origin_mm = {0.0, std::abs(far32.origin_mm[1] - far.origin_mm[1]) + 1e-6, 0.0};
  CHECK_THROWS_WITH(compare_masks(box_mask(centred, {2, 2, 2}, {5, 5, 5}), box_mask(shifted, {2, 2, 2}, {5, 5, 5})),
                    Catch::Contains("origin"));
  // 1e-3 mm far from the origin is more than float32 rounding: refused.
  Grid far_shifted = far;
  far_shifted.origin_mm[2] += 1e-3;
  CHECK_THROWS_WITH(compare_masks(box_mask(far, {2, 2, 2}, {5, 5, 5}), box_mask(far_shifted, {2, 2, 2}, {5, 5, 5})),
                    Catch::Contains("origin"));
  // voxel vector not matching its grid
  Mask broken = a;
  broken.voxels.pop_back();
  CHECK_THROWS_AS(compare_masks(broken, a), InvalidInput);
  CHECK_THROWS_AS(compare_masks(a, broken), InvalidInput);
  CHECK_THROWS_AS(surface_voxels(broken), InvalidInput);
  CHECK_THROWS_AS(squared_distance_transform_mm2(broken), InvalidInput);
}

TEST_CASE("metrics: empty masks", "[evaluate]") {
  const Grid g = make_grid({8, 8, 8}, {1, 1, 1});
  const Mask empty(g, 0), cube = box_mask(g, {2, 2, 2}, {5, 5, 5});

  const SegmentationMetrics both = compare_masks(empty, empty);
  CHECK(both.dice == 1.0);
  CHECK(both.jaccard == 1.0);
  CHECK(both.voe_percent == 0.0);
  CHECK(both.rvd_percent == 0.0);
  CHECK(both.assd_mm == 0.0);
  CHECK(both.rmssd_mm == 0.0);
  CHECK(both.max_sd_mm == 0.0);
  CHECK(sliver07_scores(both).total == 100.0);

  const SegmentationMetrics no_test = compare_masks(empty, cube);
  CHECK(no_test.dice == 0.0);
  CHECK(no_test.jaccard == 0.0);
  CHECK(no_test.voe_percent == 100.0);
  CHECK(no_test.rvd_percent == -100.0);
  CHECK(no_test.assd_mm == kInf);
  CHECK(no_test.rmssd_mm == kInf);
  CHECK(no_test.max_sd_mm == kInf);
  CHECK(no_test.reference_voxels == 27);
  const Sliver07Scores sn = sliver07_scores(no_test);
  CHECK(sn.voe == 0.0);
  CHECK(sn.rvd == 0.0);
  CHECK(sn.assd == 0.0);
  CHECK(sn.total == 0.0);

  const SegmentationMetrics no_ref = compare_masks(cube, empty);
  CHECK(no_ref.dice == 0.0);
  CHECK(no_ref.voe_percent == 100.0);
  CHECK(no_ref.rvd_percent == kInf);
  CHECK(no_ref.assd_mm == kInf);
  CHECK(no_ref.max_sd_mm == kInf);
  CHECK(sliver07_scores(no_ref).total == 0.0);
}

TEST_CASE("metrics: SLIVER07 scores", "[evaluate]") {
  SegmentationMetrics m;
  m.voe_percent = 6.4;
  m.rvd_percent = -4.7;  // the magnitude is scored
  m.assd_mm = 1.0;
  m.rmssd_mm = 1.8;
  m.max_sd_mm = 19.0;
  Sliver07Scores s = sliver07_scores(m);
  CHECK(s.voe == Approx(75));
  CHECK(s.rvd == Approx(75));
  CHECK(s.assd == Approx(75));
  CHECK(s.rmssd == Approx(75));
  CHECK(s.max_sd == Approx(75));
  CHECK(s.total == Approx(75));
  m = {};
  m.voe_percent = 3.2;  // half the reference: 87.5
  m.rvd_percent = 9.4;  // twice: 50
  m.assd_mm = 4.0;      // 4x: 0
  m.rmssd_mm = 9.0;     // 5x: clamped at 0
  m.max_sd_mm = 0.0;    // 100
  s = sliver07_scores(m);
  CHECK(s.voe == Approx(87.5));
  CHECK(s.rvd == Approx(50));
  CHECK(s.assd == Approx(0).margin(1e-12));
  CHECK(s.rmssd == 0.0);
  CHECK(s.max_sd == 100.0);
  CHECK(s.total == Approx((87.5 + 50 + 0 + 0 + 100) / 5));
}

TEST_CASE("metrics: identical for any thread count", "[evaluate]") {
  const Grid g = make_grid({47, 41, 23}, {0.74, 0.74, 1.9});
  const Mask a = ball_mask(g, g.index_to_lps({22.3, 20.1, 11.4}), 14.0);
  Mask b = ball_mask(g, g.index_to_lps({24.0, 19.2, 10.7}), 12.5);
  for (std::size_t v = 0; v < b.voxels.size(); v += 97) b.voxels[v] ^= 1;  // speckle: islands and holes
  const SegmentationMetrics one = compare_masks(a, b, {.threads = 1});
  CHECK(one.assd_mm > 0);
  const Image<double> d1 = squared_distance_transform_mm2(b, 1);
  for (int t : {2, 3, 5, 16}) {
    INFO(t << " threads");
    require_identical(one, compare_masks(a, b, {.threads = t}));
    const Image<double> dt = squared_distance_transform_mm2(b, t);
    REQUIRE(std::memcmp(d1.voxels.data(), dt.voxels.data(), d1.voxels.size() * sizeof(double)) == 0);
  }
  require_identical(one, compare_masks(a, b));
}

// ---------------------------------------------------------------------------------------------- measurements [.bench]

TEST_CASE("metrics: compare_masks timing on 256 x 256 x 100 masks with 1.5 L balls", "[evaluate_bench][.bench]") {
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); };
  const Grid g = make_grid({256, 256, 100}, {0.8, 0.8, 2.0});
  const double r = std::cbrt(1.5e6 * 3.0 / (4.0 * M_PI));  // 71.0 mm
  const Vec3 c = g.index_to_lps({127.5, 127.5, 49.5});
  const Mask a = ball_mask(g, c, r), b = ball_mask(g, c + Vec3{2.5, -1.5, 3.0}, r * 1.02);
  for (int threads : {1, 2, 0}) {
    const auto t0 = Clock::now();
    const std::clock_t c0 = std::clock();  // process CPU time: meaningful on a loaded machine
    const SegmentationMetrics m = compare_masks(a, b, {.threads = threads});
    const double cpu_ms = 1000.0 * static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    WARN("compare_masks, threads " << threads << ": " << ms(Clock::now() - t0) << " ms wall, " << cpu_ms
                                   << " ms CPU; test " << m.volume_test_ml << " ml, reference " << m.volume_reference_ml
                                   << " ml, dice " << m.dice << ", ASSD " << m.assd_mm << " mm, MaxSD " << m.max_sd_mm
                                   << " mm, surfaces " << m.test_surface_voxels << " + " << m.reference_surface_voxels);
  }
  const auto t0 = Clock::now();
  const Image<double> d = squared_distance_transform_mm2(a, 0);
  WARN("full-grid squared_distance_transform_mm2 (6.5 M voxels), all threads: " << ms(Clock::now() - t0) << " ms");
}
