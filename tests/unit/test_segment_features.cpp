// Segment groundwork: feature predicates (window, percentile, gradient, GMM, combinations), correspondence search
// along normals, the batched parallel search and the search-length schedule, on synthetic spheres built here.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <functional>
#include <random>

#include "pipeline/errors.h"
#include "stages/segment/correspondence.h"
#include "stages/segment/features.h"

namespace {

using namespace psm;

constexpr int kN = 64;
const Vec3 kCentre{32.0, 32.0, 32.0};  // LPS mm == index (spacing 1, origin 0, identity direction)

Volume make_volume(const std::function<double(const Vec3&)>& f) {
  Grid g;
  g.size = {kN, kN, kN};
  Volume v(g);
  for (int k = 0; k < kN; ++k)
    for (int j = 0; j < kN; ++j)
      for (int i = 0; i < kN; ++i) v.at(i, j, k) = static_cast<float>(f(Vec3{double(i), double(j), double(k)}));
  return v;
}

double dist(const Vec3& a, const Vec3& b) { return norm(a - b); }

//! Bright ball (radius 20 mm, value `organ`) in `background`, optional Gaussian noise per class.
Volume sphere_volume(double organ, double background, double organ_sigma, double bg_sigma, unsigned seed = 7,
                     Vec3 centre = kCentre) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  return make_volume([&](const Vec3& p) {
    const double z = n01(rng);
    return dist(p, centre) <= 20.0 ? organ + organ_sigma * z : background + bg_sigma * z;
  });
}

//! Fibonacci directions on the unit sphere.
std::vector<Vec3> directions(int n) {
  std::vector<Vec3> d;
  const double ga = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / n, r = std::sqrt(1.0 - z * z);
    d.push_back({r * std::cos(ga * i), r * std::sin(ga * i), z});
  }
  return d;
}

//! Fraction of voxels with the expected class, away from the boundary (|dist - 20| > 2 mm).
double accuracy_away_from_boundary(const FeatureModel& m, const Volume& v, Vec3 centre = kCentre) {
  std::size_t ok = 0, total = 0;
  for (int k = 0; k < kN; ++k)
    for (int j = 0; j < kN; ++j)
      for (int i = 0; i < kN; ++i) {
        const Vec3 p{double(i), double(j), double(k)};
        const double r = dist(p, centre);
        if (std::abs(r - 20.0) <= 2.0) continue;
        ++total;
        ok += is_feature(m, v, p) == (r > 20.0) ? 1 : 0;
      }
  return double(ok) / double(total);
}

FeatureOptions only(bool window, bool percentile, bool gradient, bool gmm) {
  FeatureOptions o;
  o.window = window;
  o.percentile = percentile;
  o.gradient = gradient;
  o.gmm = gmm;
  return o;
}

}  // namespace

TEST_CASE("window predicate from a seed sphere marks outside, not inside", "[segment]") {
  const Volume clean = sphere_volume(100, 0, 0, 0);
  const FeatureModel m = fit_feature_model(clean, {kCentre}, 8.0, FeatureOptions{});
  CHECK(m.window.lo == 100.0);
  CHECK(m.window.hi == 100.0);
  CHECK(m.seeds.at(0).voxel_count > 2000);
  CHECK(accuracy_away_from_boundary(m, clean) == 1.0);
  CHECK(describe(m).find("window[100, 100]") != std::string::npos);
  CHECK(to_json(m)["kinds"][0] == "window");
  // Outside the volume is a feature.
  CHECK(is_feature(m, clean, {-1.0, 32.0, 32.0}));
  CHECK(is_feature(m, clean, {32.0, 32.0, 63.5}));

  const Volume noisy = sphere_volume(100, 0, 5, 5);
  const FeatureModel mn = fit_feature_model(noisy, {kCentre}, 8.0, FeatureOptions{});
  const double acc = accuracy_away_from_boundary(mn, noisy);
  std::printf("[segment] noisy window [%.1f, %.1f]: voxel accuracy away from boundary %.5f\n", mn.window.lo,
              mn.window.hi, acc);
  CHECK(acc > 0.99);
}

TEST_CASE("percentile window is robust to outliers planted in the seed sphere, min/max is not", "[segment]") {
  Volume v = sphere_volume(100, 0, 3, 3);
  v.at(30, 32, 32) = 0.0f;  // a few outliers inside the seed sphere
  v.at(34, 33, 31) = -50.0f;
  v.at(32, 28, 33) = 900.0f;
  const FeatureModel thesis = fit_feature_model(v, {kCentre}, 8.0, only(true, false, false, false));
  const FeatureModel robust = fit_feature_model(v, {kCentre}, 8.0, only(false, true, false, false));
  std::printf("[segment] outliers: min/max window [%.1f, %.1f], percentile window [%.1f, %.1f]\n", thesis.window.lo,
              thesis.window.hi, robust.percentile.lo, robust.percentile.hi);
  CHECK_FALSE(is_feature(thesis, v, {50.0, 50.0, 50.0}));  // background (0 +- 3) falls inside [-50, 900]
  CHECK(accuracy_away_from_boundary(thesis, v) < 0.7);
  CHECK(is_feature(robust, v, {50.0, 50.0, 50.0}));
  const double acc = accuracy_away_from_boundary(robust, v);
  std::printf("[segment] percentile window accuracy away from boundary %.5f\n", acc);
  CHECK(acc > 0.99);
}

TEST_CASE("gradient predicate fires at the boundary, not in the flat inside or outside", "[segment]") {
  const Volume v = sphere_volume(100, 0, 0, 0);
  FeatureOptions o = only(false, false, true, false);
  o.gradient_floor_per_mm = 1.0;  // noise-free: the in-sphere spread is 0
  const FeatureModel m = fit_feature_model(v, {kCentre}, 8.0, o);
  CHECK(m.gradient_threshold_per_mm == 1.0);
  for (const Vec3& d : directions(50)) {
    CHECK(is_feature(m, v, kCentre + 20.0 * d));
    CHECK_FALSE(is_feature(m, v, kCentre + 15.0 * d));
    CHECK_FALSE(is_feature(m, v, kCentre + 25.0 * d));
  }
}

TEST_CASE("GMM recovers a two-class noisy volume; EM is deterministic", "[segment]") {
  const Volume v = sphere_volume(150, 50, 8, 12);  // variances 64 and 144
  FeatureOptions o = only(false, false, false, true);
  o.gmm_components = 2;
  const FeatureModel m = fit_feature_model(v, {kCentre}, 10.0, o);  // neighbourhood ball of 30 mm
  REQUIRE(m.gmm.components.size() == 2);
  const auto& bg = m.gmm.components[0];
  const auto& organ = m.gmm.components[1];
  std::printf("[segment] GMM: bg mean %.3f var %.2f w %.3f | organ mean %.3f var %.2f w %.3f | ll %.1f, %d it, %s\n",
              bg.mean, bg.variance, bg.weight, organ.mean, organ.variance, organ.weight, m.gmm.log_likelihood,
              m.gmm.iterations, m.gmm.converged ? "converged" : "not converged");
  CHECK(std::abs(bg.mean - 50) < 0.02 * 50);
  CHECK(std::abs(organ.mean - 150) < 0.02 * 150);
  CHECK(std::abs(bg.variance - 144) < 0.1 * 144);
  CHECK(std::abs(organ.variance - 64) < 0.1 * 64);
  CHECK(m.gmm.converged);
  CHECK(m.gmm_organ == std::vector<int>{1});
  const double acc = accuracy_away_from_boundary(m, v);
  std::printf("[segment] GMM voxel accuracy away from boundary %.5f\n", acc);
  CHECK(acc >= 0.99);

  const FeatureModel again = fit_feature_model(v, {kCentre}, 10.0, o);
  CHECK(again.gmm.log_likelihood == m.gmm.log_likelihood);
  CHECK(again.gmm.iterations == m.gmm.iterations);
  for (std::size_t c = 0; c < 2; ++c) {
    CHECK(again.gmm.components[c].mean == m.gmm.components[c].mean);
    CHECK(again.gmm.components[c].variance == m.gmm.components[c].variance);
    CHECK(again.gmm.components[c].weight == m.gmm.components[c].weight);
  }
  CHECK(to_json(m)["gmm"]["components"].size() == 2);
}

TEST_CASE("fit_feature_model rejects bad input with typed errors", "[segment]") {
  const Volume v = sphere_volume(100, 0, 0, 0);
  CHECK_THROWS_AS(fit_feature_model(v, {}, 8.0, FeatureOptions{}), InvalidInput);
  CHECK_THROWS_AS(fit_feature_model(v, {kCentre}, 0.0, FeatureOptions{}), InvalidInput);
  CHECK_THROWS_AS(fit_feature_model(v, {{100.0, 0.0, 0.0}}, 8.0, FeatureOptions{}), InvalidSeeds);
  CHECK_THROWS_AS(fit_feature_model(v, {kCentre}, 8.0, only(false, false, false, false)), ConfigError);
}

TEST_CASE("ray search finds the boundary at sub-voxel precision, solitary and border cases", "[segment]") {
  const Volume v = sphere_volume(100, 0, 0, 0);
  const FeatureModel m = fit_feature_model(v, {kCentre}, 8.0, FeatureOptions{});
  const CorrespondenceOptions o{
      .step_mm = 1.0, .bisection_steps = 10, .skip_bright_mm = 0, .persist_voxels = 0, .edge_refine_voxels = 0, .step_edge_sigmas = 0};
  for (const Vec3& d : std::vector<Vec3>{{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, 0, -1}}) {
    const RayHit h = search_along_normal(m, v, kCentre, d, 32.0, o);
    std::printf("[segment] ray (%g, %g, %g): distance %.4f mm\n", d[0], d[1], d[2], h.distance_mm);
    CHECK(h.outcome == RayOutcome::Feature);
    CHECK(std::abs(h.distance_mm - 20.0) <= 0.5);
    CHECK(dist(h.target_lps, kCentre + h.distance_mm * d) < 1e-12);
  }
  const RayHit none = search_along_normal(m, v, kCentre, {1, 0, 0}, 19.0, o);
  CHECK(none.outcome == RayOutcome::Solitary);
  CHECK_FALSE(none.has_target());

  // An organ cut by the border: centred at x = 50, the hull of voxel centres ends at x = 63 (13 mm away).
  const Vec3 c2{50.0, 32.0, 32.0};
  const Volume cut = sphere_volume(100, 0, 0, 0, 7, c2);
  const FeatureModel mc = fit_feature_model(cut, {c2}, 8.0, FeatureOptions{});
  const RayHit b = search_along_normal(mc, cut, c2, {1, 0, 0}, 32.0, o);
  std::printf("[segment] border ray: distance %.4f mm\n", b.distance_mm);
  CHECK(b.outcome == RayOutcome::Border);
  CHECK(std::abs(b.distance_mm - 13.0) < 0.01);
  CHECK(search_along_normal(mc, cut, c2, {-1, 0, 0}, 32.0, o).outcome == RayOutcome::Feature);
  CHECK_THROWS_AS(search_along_normal(m, v, kCentre, {2, 0, 0}, 32.0, o), InvalidInput);
}

TEST_CASE("search_all is bit-identical for 1 and 2 threads", "[segment]") {
  const Volume v = sphere_volume(100, 0, 5, 5);
  const FeatureModel m = fit_feature_model(v, {kCentre}, 8.0, FeatureOptions{});
  const auto dirs = directions(3000);
  std::vector<Vec3> origins;
  for (const Vec3& d : dirs) origins.push_back(kCentre + 5.0 * d);
  const auto h1 = search_all(m, v, origins, dirs, 30.0, {.step_mm = 0.5, .threads = 1});
  const auto h2 = search_all(m, v, origins, dirs, 30.0, {.step_mm = 0.5, .threads = 2});
  const auto h0 = search_all(m, v, origins, dirs, 30.0, {.step_mm = 0.5, .threads = 0});
  REQUIRE(h1.size() == dirs.size());
  std::size_t same = 0;
  for (std::size_t i = 0; i < h1.size(); ++i)
    same += (h1[i].outcome == h2[i].outcome && h1[i].distance_mm == h2[i].distance_mm &&
             h1[i].target_lps == h2[i].target_lps && h0[i].distance_mm == h1[i].distance_mm)
                ? 1
                : 0;
  CHECK(same == h1.size());
  CHECK_THROWS_AS(search_all(m, v, origins, {}, 30.0, {}), InvalidInput);
}

TEST_CASE("search-length schedule starts at half the volume width and decays to a floor", "[segment]") {
  Grid g;
  g.size = {64, 100, 40};
  g.spacing_mm = {1.0, 1.0, 2.0};
  const SearchScheduleOptions s{};
  CHECK(search_length_mm(g, 0, s) == Approx(50.0));
  double prev = 1e300;
  for (int k = 0; k < 100; ++k) {
    const double L = search_length_mm(g, k, s);
    CHECK(L <= prev);
    CHECK(L >= 3.0);
    prev = L;
  }
  CHECK(search_length_mm(g, 99, s) == Approx(3.0));
  CHECK(search_length_mm(g, 1, s) == Approx(45.0));
  CHECK_THROWS_AS(search_length_mm(g, -1, s), InvalidInput);
}

TEST_CASE("combined predicates: AND and OR follow their definition everywhere", "[segment]") {
  const Volume v = sphere_volume(100, 0, 5, 5);
  FeatureOptions o = only(true, false, true, true);
  o.combine = FeatureCombine::Any;
  const FeatureModel any = fit_feature_model(v, {kCentre}, 10.0, o);
  o.combine = FeatureCombine::All;
  const FeatureModel all = fit_feature_model(v, {kCentre}, 10.0, o);
  CHECK(describe(any).find(" OR ") != std::string::npos);
  CHECK(describe(all).find(" AND ") != std::string::npos);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-2.0, 65.0);
  const std::uint8_t every = 1 | 4 | 8;
  for (int s = 0; s < 3000; ++s) {
    const Vec3 p{u(rng), u(rng), u(rng)};
    const Vec3 ijk = v.grid.lps_to_index(p);
    const std::uint8_t votes = feature_votes_index(any, v, ijk);
    CHECK(is_feature(any, v, p) == (votes != 0));
    CHECK(is_feature(all, v, p) == (votes == every));
  }
}

TEST_CASE("window AND gradient suppresses early stops on noise inside the organ", "[segment]") {
  // A small seed sphere under-estimates the intensity range; the thesis window then fires on noise inside the
  // organ. Requiring a strong gradient as well keeps only the boundary.
  const Volume v = sphere_volume(100, 0, 5, 5, 11);
  FeatureOptions o = only(true, false, false, false);
  const FeatureModel window = fit_feature_model(v, {kCentre}, 2.0, o);
  o.gradient = true;
  o.combine = FeatureCombine::All;
  const FeatureModel both = fit_feature_model(v, {kCentre}, 2.0, o);
  const auto dirs = directions(2000);
  const std::vector<Vec3> origins(dirs.size(), kCentre);
  // the thesis search (no psmesh additions): these cases are about the predicates
  const CorrespondenceOptions co{
      .step_mm = 0.5, .skip_bright_mm = 0, .persist_voxels = 0, .edge_refine_voxels = 0, .step_edge_sigmas = 0, .threads = 2};
  auto early = [&](const FeatureModel& m, double* mean_err) {
    const auto hits = search_all(m, v, origins, dirs, 30.0, co);
    int count = 0;
    double err = 0.0;
    for (const auto& h : hits) {
      count += h.distance_mm < 18.0 ? 1 : 0;
      err += std::abs(h.distance_mm - 20.0);
    }
    *mean_err = err / double(hits.size());
    return count;
  };
  double err_w = 0, err_b = 0;
  const int early_w = early(window, &err_w), early_b = early(both, &err_b);
  std::printf("[segment] noise: %s -> %d/2000 early stops (mean |d-20| %.2f mm); %s -> %d (%.2f mm)\n",
              describe(window).c_str(), early_w, err_w, describe(both).c_str(), early_b, err_b);
  CHECK(early_w > 20);
  CHECK(early_b == 0);
  CHECK(err_b < 1.0);
}

TEST_CASE("bright vessel touching the seed sphere: percentile stops at it, GMM with a vessel component does not",
          "[segment]") {
  // Organ 100 (radius 20), vessel 200 (a z-aligned tube of radius 2 at x = +6.5 mm), background 0, noise 4,
  // and a low outlier planted in the seed sphere.
  std::mt19937 rng(5);
  std::normal_distribution<double> n01(0.0, 1.0);
  Volume v = make_volume([&](const Vec3& p) {
    const double z = 4.0 * n01(rng);
    if (dist(p, kCentre) > 20.0) return 0.0 + z;
    const double dx = p[0] - (kCentre[0] + 6.5), dy = p[1] - kCentre[1];
    return (dx * dx + dy * dy <= 4.0 ? 200.0 : 100.0) + z;
  });
  v.at(29, 32, 32) = -5.0f;
  const Vec3 px{1, 0, 0};
  const CorrespondenceOptions co{.step_mm = 0.5, .skip_bright_mm = 0, .persist_voxels = 0, .edge_refine_voxels = 0, .step_edge_sigmas = 0};
  auto ray = [&](const FeatureModel& m) { return search_along_normal(m, v, kCentre, px, 30.0, co).distance_mm; };

  const FeatureModel window = fit_feature_model(v, {kCentre}, 8.0, only(true, false, false, false));
  // The vessel holds ~4.5 % of the seed sphere's voxels: a 95th percentile treats it as outliers.
  FeatureOptions po = only(false, true, false, false);
  po.percentile_hi = 95.0;
  const FeatureModel pct = fit_feature_model(v, {kCentre}, 8.0, po);
  FeatureOptions g = only(false, false, false, true);
  g.percentile_hi = 95.0;
  g.gmm_components = 3;
  g.gmm_organ_share_min = 0.01;
  const FeatureModel gmm = fit_feature_model(v, {kCentre}, 8.0, g);
  g.percentile = true;
  g.combine = FeatureCombine::All;
  const FeatureModel pct_and_gmm = fit_feature_model(v, {kCentre}, 8.0, g);
  std::printf("[segment] vessel: share of vessel in seed sphere %.3f\n", gmm.gmm_organ_share.at(2));
  for (const auto* m : {&window, &pct, &gmm, &pct_and_gmm})
    std::printf("[segment] vessel: %s -> +x hit at %.2f mm\n", describe(*m).c_str(), ray(*m));
  CHECK(ray(pct) < 5.0);                          // stops at the vessel wall (4.5 mm)
  CHECK(std::abs(ray(window) - 20.0) > 1.0);      // the planted outlier widens the window into the background
  CHECK(gmm.gmm_organ.size() == 2);
  CHECK(std::abs(ray(gmm) - 20.0) < 1.0);
  CHECK(std::abs(ray(pct_and_gmm) - 20.0) < 1.0);
}

TEST_CASE("search additions: edge refinement, speckle persistence, bright-run skipping", "[segment]") {
  // A 1-D scene along +x (0.5 mm voxels): organ 100, an edge ramping linearly to 0 between x = 20 and 22 mm (half
  // level 50 at x = 21), optionally a single dark voxel at x = 10 (speckle) or a bright slab of 160 on [8, 10] mm.
  auto scene = [](bool speckle, bool slab) {
    Grid g;
    g.size = {60, 7, 7};
    g.spacing_mm = {0.5, 0.5, 0.5};
    Volume v(g, 100.0f);
    for (std::int64_t k = 0; k < 7; ++k)
      for (std::int64_t j = 0; j < 7; ++j)
        for (std::int64_t i = 0; i < 60; ++i) {
          const double x = 0.5 * static_cast<double>(i);
          double val = std::clamp(100.0 - 50.0 * (x - 20.0), 0.0, 100.0);
          if (speckle && i == 20) val = 0.0;
          if (slab && x >= 8.0 && x <= 10.0) val = 160.0;
          v.at(i, j, k) = static_cast<float>(val);
        }
    return v;
  };
  const Vec3 origin{3.0, 1.5, 1.5}, dir{1, 0, 0};
  FeatureOptions fo;
  fo.window = false;
  fo.percentile = true;
  auto hit_x = [&](const Volume& v, const CorrespondenceOptions& co) {
    const FeatureModel m = fit_feature_model(v, {origin}, 1.0, fo);
    const RayHit h = search_along_normal(m, v, origin, dir, 30.0, co);
    REQUIRE(h.outcome == RayOutcome::Feature);
    return h.target_lps[0];
  };
  const CorrespondenceOptions thesis{.step_mm = 0.25, .skip_bright_mm = 0, .persist_voxels = 0, .edge_refine_voxels = 0, .step_edge_sigmas = 0};
  CorrespondenceOptions refine = thesis;
  refine.edge_refine_voxels = 6.0;  // 3 mm: the whole ramp
  CHECK(hit_x(scene(false, false), thesis) == Approx(20.0).margin(0.01));  // leaves the window at the ramp's start
  CHECK(hit_x(scene(false, false), refine) == Approx(21.0).margin(0.02));  // half-way down the ramp

  CorrespondenceOptions persist = refine;
  persist.persist_voxels = 3.0;
  CHECK(hit_x(scene(true, false), thesis) < 10.0);                          // stops at the speckle
  CHECK(hit_x(scene(true, false), persist) == Approx(21.0).margin(0.02));   // passes it

  CorrespondenceOptions skip = refine;
  skip.skip_bright_mm = 12.0;
  skip.resume_mm = 2.0;
  CHECK(hit_x(scene(false, true), thesis) < 8.0);                           // stops at the bright slab
  CHECK(hit_x(scene(false, true), skip) == Approx(21.0).margin(0.02));      // passes it
  skip.skip_bright_mm = 1.0;                                                // slab longer than allowed: stops
  CHECK(hit_x(scene(false, true), skip) < 8.5);
}

TEST_CASE("edge refinement: counted in acquisition voxels along the ray, and not toward a brighter neighbour",
          "[segment]") {
  // Organ 100 along +x (0.5 mm work voxels), then an edge ramping linearly to `beyond` between x = 20 and 24 mm:
  // half-way (the 50 % partial-volume surface of a 4 mm-thick acquisition voxel) at x = 22.
  auto scene = [](double beyond) {
    Grid g;
    g.size = {70, 7, 7};
    g.spacing_mm = {0.5, 0.5, 0.5};
    Volume v(g, 100.0f);
    for (std::int64_t k = 0; k < 7; ++k)
      for (std::int64_t j = 0; j < 7; ++j)
        for (std::int64_t i = 0; i < 70; ++i) {
          const double x = 0.5 * static_cast<double>(i), a = std::clamp((x - 20.0) / 4.0, 0.0, 1.0);
          v.at(i, j, k) = static_cast<float>(100.0 + a * (beyond - 100.0));
        }
    return v;
  };
  const Vec3 origin{3.0, 1.5, 1.5};
  FeatureOptions fo;
  fo.window = false;
  fo.percentile = true;
  auto hit_x = [&](const Volume& v, const Vec3& dir, const CorrespondenceOptions& co) {
    const FeatureModel m = fit_feature_model(v, {origin}, 1.0, fo);
    const RayHit h = search_along_normal(m, v, origin, dir, 30.0, co);
    REQUIRE(h.outcome == RayOutcome::Feature);
    return h.target_lps[0];
  };
  CorrespondenceOptions co{.step_mm = 0.25, .skip_bright_mm = 0, .persist_voxels = 0, .edge_refine_voxels = 2.0,
                           .step_edge_sigmas = 0};
  const Volume dark = scene(0.0);
  const Grid& g = dark.grid;
  // Work voxels only: R = 2 x 0.5 mm, the crossing at 22 mm is out of reach of the window exit near 20 mm.
  CHECK(edge_voxel_mm(g, {1, 0, 0}, co) == Approx(0.5));
  CHECK(hit_x(dark, {1, 0, 0}, co) < 21.5);
  // A 4 mm-thick acquisition voxel along x (2 mm in y, 0.5 mm in z): R = 2 x 4 mm along x.
  co.acquisition_axes_mm = {Vec3{4, 0, 0}, Vec3{0, 2, 0}, Vec3{0, 0, 0.5}};
  CHECK(edge_voxel_mm(g, {1, 0, 0}, co) == Approx(4.0));
  CHECK(edge_voxel_mm(g, {0, 0, 1}, co) == Approx(0.5));
  CHECK(edge_voxel_mm(g, {0, 1, 0}, co) == Approx(2.0));
  CHECK(edge_voxel_mm(g, {std::sqrt(0.5), std::sqrt(0.5), 0}, co) == Approx(std::sqrt(10.0)));
  CHECK(hit_x(dark, {1, 0, 0}, co) == Approx(22.0).margin(0.05));
  // An acquisition finer than the work grid never shrinks the range below one work voxel.
  CorrespondenceOptions fine = co;
  fine.acquisition_axes_mm = {Vec3{0.1, 0, 0}, Vec3{0, 0.1, 0}, Vec3{0, 0, 0.1}};
  CHECK(edge_voxel_mm(g, {1, 0, 0}, fine) == Approx(0.5));

  // The same ramp up to 300, brighter than the organ: the hit stays at the window exit unless edge_refine_bright.
  const Volume bright = scene(300.0);
  const double exit_x = hit_x(bright, {1, 0, 0}, CorrespondenceOptions{.step_mm = 0.25, .skip_bright_mm = 0,
                                                                        .persist_voxels = 0, .edge_refine_voxels = 0,
                                                                        .step_edge_sigmas = 0});
  CHECK(exit_x < 20.5);
  CHECK(hit_x(bright, {1, 0, 0}, co) == Approx(exit_x).margin(1e-9));
  co.edge_refine_bright = true;
  CHECK(hit_x(bright, {1, 0, 0}, co) == Approx(22.0).margin(0.05));
}

TEST_CASE("step-edge evidence stops rays at a faint boundary the window misses, not on noise", "[segment]") {
  // Organ 60 (ball of radius 20 mm) against a neighbour of 50, noise sigma 3 in both (as liver against body-wall
  // muscle in CT): the widened percentile window reaches down to ~51, so about 40 % of the neighbour's voxels are no
  // feature and the speckle persistence passes the rest. The step test sees block means 10 (3.3 sigma) away.
  const Volume v = sphere_volume(60, 50, 3, 3, 13);
  FeatureModel m = fit_feature_model(v, {kCentre}, 8.0, only(false, true, false, false));
  REQUIRE(m.organ_sigma > 2.5);
  REQUIRE(m.organ_sigma < 3.5);  // IQR / 1.349 of N(60, 3) samples
  REQUIRE(m.percentile.lo < 52.0);
  const auto dirs = directions(1000);
  const std::vector<Vec3> origins(dirs.size(), kCentre);
  CorrespondenceOptions with{.step_mm = 0.5};  // the psmesh defaults: persistence, edge refinement, step edge 3 sigma
  CorrespondenceOptions without = with;
  without.step_edge_sigmas = 0;
  m.step_noise = measure_step_noise(m, v, with);
  // block means of 4 samples over 2 voxels of independent voxel noise: their difference is less noisy than a voxel
  CHECK(m.step_noise > 0.5 * m.organ_sigma);
  CHECK(m.step_noise < m.organ_sigma);
  auto near_boundary = [&](const CorrespondenceOptions& co, int* early) {
    const auto hits = search_all(m, v, origins, dirs, 30.0, co);
    int ok = 0;
    *early = 0;
    for (const auto& h : hits) {
      ok += h.has_target() && std::abs(h.distance_mm - 20.0) <= 2.0 ? 1 : 0;
      *early += h.has_target() && h.distance_mm < 18.0 ? 1 : 0;
    }
    return double(ok) / double(hits.size());
  };
  int early_with = 0, early_without = 0;
  const double ok_with = near_boundary(with, &early_with), ok_without = near_boundary(without, &early_without);
  std::printf("[segment] faint boundary (60 vs 50, sigma 3): within 2 mm of it %.3f with the step test, %.3f without; "
              "early stops %d / %d of 1000\n", ok_with, ok_without, early_with, early_without);
  CHECK(ok_with > 0.9);
  CHECK(ok_without < 0.6);
  CHECK(early_with <= 10);

  // Organ against background 0: the window finds the edge first; the step test neither moves the hits (they stay at
  // the 50 % crossing, 20 mm) nor stops rays on noise inside.
  const Volume b = sphere_volume(60, 0, 3, 3, 17);
  FeatureModel mb = fit_feature_model(b, {kCentre}, 8.0, only(false, true, false, false));
  mb.step_noise = measure_step_noise(mb, b, with);
  const auto hw = search_all(mb, b, origins, dirs, 30.0, with);
  const auto ho = search_all(mb, b, origins, dirs, 30.0, without);
  int same = 0;
  for (std::size_t i = 0; i < hw.size(); ++i) same += std::abs(hw[i].distance_mm - ho[i].distance_mm) < 0.5 ? 1 : 0;
  CHECK(same >= 990);
}
