// Preprocessing: isotropic grids, trilinear resampling, ROI and its growth, crop, anisotropic smoothing, cancellation.
#include <algorithm>
#include <atomic>
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "pipeline/errors.h"
#include "samples/phantom.h"
#include "stages/preprocess/preprocess.h"
#include "support/test_support.h"

namespace {

using namespace psm;

Grid oblique_grid() {
  Grid g;
  g.size = {20, 30, 8};
  g.spacing_mm = {0.7, 0.9, 2.5};
  g.origin_mm = {-31.5, 12.25, 104.0};
  g.direction = test::rotation({1.0, 2.0, 3.0}, 0.5);
  return g;
}

Vec3 axis(const Grid& g, int a) { return {g.direction[0][a], g.direction[1][a], g.direction[2][a]}; }

//! LPS corner of the outer box (voxel faces): corner bits select lo (-0.5) or hi (size - 0.5) per axis.
Vec3 outer_corner(const Grid& g, int bits) {
  Vec3 ijk;
  for (int a = 0; a < 3; ++a) ijk[a] = (bits >> a & 1) ? static_cast<double>(g.size[a]) - 0.5 : -0.5;
  return g.index_to_lps(ijk);
}

Volume random_volume(const Grid& g, std::uint32_t seed) {
  Volume v(g);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-100.0f, 100.0f);
  for (float& x : v.voxels) x = u(rng);
  return v;
}

double linear_field(const Vec3& p) { return 0.31 * p[0] - 0.27 * p[1] + 0.53 * p[2] + 7.5; }

Volume linear_volume(const Grid& g) {
  Volume v(g);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        v.at(i, j, k) = static_cast<float>(linear_field(g.index_to_lps({double(i), double(j), double(k)})));
  return v;
}

SeedSet one_organ(const std::vector<Vec3>& points) {
  OrganSeeds o;
  o.organ = "organ";
  for (std::size_t s = 0; s < points.size(); ++s) o.points.push_back({std::to_string(s), points[s]});
  return {o};
}

//! A 1 mm grid with background ~0 and a bright box (100) over the index box [lo, hi), light noise.
Volume box_organ(const Index3& size, const Index3& lo, const Index3& hi) {
  Grid g;
  g.size = size;
  g.origin_mm = {10.0, -20.0, 5.0};
  Volume v(g);
  std::mt19937 rng(7);
  std::normal_distribution<float> noise(0.0f, 4.0f);
  for (std::int64_t k = 0; k < size[2]; ++k)
    for (std::int64_t j = 0; j < size[1]; ++j)
      for (std::int64_t i = 0; i < size[0]; ++i) {
        const bool in = i >= lo[0] && i < hi[0] && j >= lo[1] && j < hi[1] && k >= lo[2] && k < hi[2];
        v.at(i, j, k) = (in ? 100.0f : 0.0f) + noise(rng);
      }
  return v;
}

}  // namespace

TEST_CASE("isotropic_grid keeps the physical extent of an oblique anisotropic grid", "[preprocess]") {
  const Grid in = oblique_grid();
  SECTION("divisible extent: outer faces coincide") {
    const Grid out = isotropic_grid(in, 0.5);  // extents 14, 27, 20 mm
    CHECK(out.size == Index3{28, 54, 40});
    CHECK(out.spacing_mm == Vec3{0.5, 0.5, 0.5});
    CHECK(out.direction == in.direction);
    double worst = 0.0;
    for (int c = 0; c < 8; ++c) worst = std::max(worst, norm(outer_corner(out, c) - outer_corner(in, c)));
    CHECK(worst <= 1e-9 * 27.0);
  }
  SECTION("non-divisible extent: centred, faces within half a new voxel per axis") {
    const double s = 0.8;  // 17.5, 33.75, 25 voxels
    const Grid out = isotropic_grid(in, s);
    CHECK(out.size == Index3{18, 34, 25});
    for (int c = 0; c < 8; ++c) {
      const Vec3 d = outer_corner(out, c) - outer_corner(in, c);
      for (int a = 0; a < 3; ++a) CHECK(std::abs(dot(d, axis(in, a))) <= 0.5 * s + 1e-9);
    }
    const Vec3 centre_in = in.index_to_lps({9.5, 14.5, 3.5});
    const Vec3 centre_out = out.index_to_lps({8.5, 16.5, 12.0});
    CHECK(norm(centre_out - centre_in) < 1e-9);
  }
  SECTION("at least one voxel, positive spacing") {
    CHECK(isotropic_grid(in, 100.0).size == Index3{1, 1, 1});
    CHECK_THROWS_AS(isotropic_grid(in, 0.0), InvalidInput);
    CHECK_THROWS_AS(isotropic_grid(in, -1.0), InvalidInput);
  }
}

TEST_CASE("trilinear resampling is exact on linear fields inside the hull of input centres", "[preprocess]") {
  const Grid in_grid = oblique_grid();
  const Volume in = linear_volume(in_grid);
  // Two outputs: the isotropic grid, and a grid rotated against the input (exercises the full affine index map).
  Grid rotated = isotropic_grid(in_grid, 0.6);
  rotated.direction = test::rotation({-1.0, 0.5, 2.0}, 1.1);
  for (const Grid& out_grid : {isotropic_grid(in_grid, 0.6), rotated}) {
    const Volume out = resample_trilinear(in, out_grid);
    REQUIRE(out.voxels.size() == static_cast<std::size_t>(out_grid.voxel_count()));
    double max_err = 0.0;
    std::int64_t inside = 0;
    for (std::int64_t k = 0; k < out_grid.size[2]; ++k)
      for (std::int64_t j = 0; j < out_grid.size[1]; ++j)
        for (std::int64_t i = 0; i < out_grid.size[0]; ++i) {
          const Vec3 p = out_grid.index_to_lps({double(i), double(j), double(k)});
          if (!in_grid.contains_index(in_grid.lps_to_index(p))) continue;
          ++inside;
          max_err = std::max(max_err, std::abs(out.at(i, j, k) - linear_field(p)));
        }
    CHECK(inside > 1000);
    CHECK(max_err < 1e-4);
  }
}

TEST_CASE("trilinear resampling keeps a constant field constant everywhere", "[preprocess]") {
  const Grid in_grid = oblique_grid();
  const Volume in(in_grid, 42.5f);
  Grid out_grid = isotropic_grid(in_grid, 0.75);
  out_grid.direction = test::rotation({0.0, 1.0, 1.0}, 0.7);  // partly outside the input: clamped to the edge
  const Volume out = resample_trilinear(in, out_grid);
  CHECK(std::all_of(out.voxels.begin(), out.voxels.end(), [](float v) { return v == 42.5f; }));
}

TEST_CASE("resampling onto the same grid is the identity", "[preprocess]") {
  const Volume in = random_volume(oblique_grid(), 1);
  const Volume out = resample_trilinear(in, in.grid);
  CHECK(out.voxels == in.voxels);
}

TEST_CASE("resampling matches sample_trilinear and does not depend on the thread count", "[preprocess]") {
  const Volume in = random_volume(oblique_grid(), 2);
  Grid out_grid = isotropic_grid(in.grid, 0.45);
  out_grid.direction = test::rotation({2.0, -1.0, 0.5}, 0.3);
  const Volume one = resample_trilinear_with_threads(in, out_grid, 1);
  const Volume two = resample_trilinear_with_threads(in, out_grid, 2);
  const Volume five = resample_trilinear_with_threads(in, out_grid, 5);
  CHECK(one.voxels == two.voxels);
  CHECK(one.voxels == five.voxels);
  double max_diff = 0.0;
  for (std::int64_t k = 0; k < out_grid.size[2]; k += 3)
    for (std::int64_t j = 0; j < out_grid.size[1]; j += 3)
      for (std::int64_t i = 0; i < out_grid.size[0]; i += 3) {
        const Vec3 ijk = in.grid.lps_to_index(out_grid.index_to_lps({double(i), double(j), double(k)}));
        max_diff = std::max(max_diff, double(std::abs(one.at(i, j, k) - sample_trilinear(in, ijk))));
      }
  CHECK(max_diff < 1e-3);  // float values in [-100, 100]; the two differ only in the last bits of the index
}

TEST_CASE("resampling reports progress and honours cancellation", "[preprocess]") {
  const Volume in = random_volume(oblique_grid(), 3);
  const Grid out_grid = isotropic_grid(in.grid, 0.3);
  std::atomic<bool> cancel{false};
  std::atomic<int> reports{0};
  std::atomic<double> last{0.0};
  const Progress p(
      [&](double f) {
        ++reports;
        last = f;
      },
      &cancel);
  resample_trilinear(in, out_grid, p);
  CHECK(reports.load() >= out_grid.size[2]);
  CHECK(last.load() == Approx(1.0));
  const Progress cancel_at_first([&](double) { cancel = true; }, &cancel);
  CHECK_THROWS_AS(resample_trilinear(in, out_grid, cancel_at_first), Cancelled);
}

TEST_CASE("seed_roi contains every seed with the margin and is clipped to the grid", "[preprocess]") {
  Grid g;
  g.size = {100, 80, 40};
  g.spacing_mm = {0.8, 1.0, 2.0};
  g.origin_mm = {-40.0, 10.0, -30.0};
  g.direction = test::rotation({0.2, 0.3, 1.0}, 0.4);
  const double margin = 7.0;
  const std::vector<Vec3> idx = {{30.3, 40.0, 20.5}, {55.9, 33.2, 18.0}, {42.0, 47.7, 24.2}};
  std::vector<Vec3> lps;
  for (const Vec3& c : idx) lps.push_back(g.index_to_lps(c));
  const IndexBox box = seed_roi(g, one_organ(lps), margin);
  for (int a = 0; a < 3; ++a) {
    double lo = 1e30, hi = -1e30;
    for (const Vec3& c : idx) lo = std::min(lo, c[a]), hi = std::max(hi, c[a]);
    const double m = margin / g.spacing_mm[a];
    CHECK(box.lo[a] <= lo - m);
    CHECK(box.hi[a] - 1 >= hi + m);
    CHECK(box.lo[a] >= lo - m - 2.0);  // tight: at most the ceil of the margin and the floor of the index
    CHECK(box.hi[a] - 1 <= hi + m + 2.0);
  }
  SECTION("clipped at the grid's faces") {
    const IndexBox near = seed_roi(g, one_organ({g.index_to_lps({1.0, 78.5, 2.0})}), margin);
    CHECK(near.lo == Index3{0, 78 - 7, 0});
    CHECK(near.hi[0] == 1 + 9 + 1);
    CHECK(near.hi[1] == 80);
    CHECK(near.hi[2] == 2 + 4 + 1);
    const IndexBox all = seed_roi(g, one_organ({g.index_to_lps({50, 40, 20})}), 1000.0);
    CHECK(all.lo == Index3{0, 0, 0});
    CHECK(all.hi == g.size);
  }
  CHECK_THROWS_AS(seed_roi(g, {}, margin), InvalidInput);
}

TEST_CASE("crop keeps physical positions and values", "[preprocess]") {
  const Volume in = random_volume(oblique_grid(), 4);
  const IndexBox box{{3, 5, 2}, {17, 29, 7}};
  const Volume c = crop(in, box);
  CHECK(c.grid.size == Index3{14, 24, 5});
  CHECK(c.grid.spacing_mm == in.grid.spacing_mm);
  CHECK(c.grid.direction == in.grid.direction);
  CHECK(norm(c.grid.index_to_lps({0, 0, 0}) - in.grid.index_to_lps({3, 5, 2})) < 1e-12);
  CHECK(norm(c.grid.index_to_lps({4, 7, 1}) - in.grid.index_to_lps({7, 12, 3})) < 1e-9);
  bool same = true;
  for (std::int64_t k = 0; k < 5; ++k)
    for (std::int64_t j = 0; j < 24; ++j)
      for (std::int64_t i = 0; i < 14; ++i) same = same && c.at(i, j, k) == in.at(i + 3, j + 5, k + 2);
  CHECK(same);
  CHECK_THROWS_AS(crop(in, IndexBox{{0, 0, 0}, {21, 5, 5}}), InvalidInput);
  CHECK_THROWS_AS(crop(in, IndexBox{{4, 0, 0}, {4, 5, 5}}), InvalidInput);
}

TEST_CASE("grow_roi_to_organ follows an organ past the ROI and stops at the exam border", "[preprocess]") {
  const CropOptions options{.margin_mm = 10.0, .max_growth_steps = 4};
  SECTION("organ extends past the ROI along i, to the exam's own face") {
    const Volume exam = box_organ({80, 64, 60}, {5, 24, 24}, {80, 36, 36});
    const SeedSet seeds = one_organ({exam.grid.index_to_lps({40, 30, 30})});
    const IndexBox roi = seed_roi(exam.grid, seeds, options.margin_mm);
    CHECK(roi.lo == Index3{30, 20, 20});
    CHECK(roi.hi == Index3{51, 41, 41});
    int steps = -1;
    const IndexBox grown = grow_roi_to_organ(exam, seeds, roi, options, &steps);
    CHECK(steps == 3);  // lo 30 -> 20 -> 10 -> 0, hi 51 -> 61 -> 71 -> 80; then both at the exam's faces
    CHECK(grown.lo == Index3{0, 20, 20});
    CHECK(grown.hi == Index3{80, 41, 41});
    SECTION("limited by max_growth_steps") {
      int one = -1;
      const IndexBox g1 = grow_roi_to_organ(exam, seeds, roi, {.margin_mm = 10.0, .max_growth_steps = 1}, &one);
      CHECK(one == 1);
      CHECK(g1.lo == Index3{20, 20, 20});
      CHECK(g1.hi == Index3{61, 41, 41});
    }
  }
  SECTION("organ inside the ROI: no growth") {
    const Volume exam = box_organ({80, 64, 60}, {33, 24, 24}, {47, 36, 36});
    const SeedSet seeds = one_organ({exam.grid.index_to_lps({40, 30, 30})});
    const IndexBox roi = seed_roi(exam.grid, seeds, options.margin_mm);
    int steps = -1;
    const IndexBox grown = grow_roi_to_organ(exam, seeds, roi, options, &steps);
    CHECK(steps == 0);
    CHECK(grown.lo == roi.lo);
    CHECK(grown.hi == roi.hi);
  }
}

TEST_CASE("grow_roi_to_organ does not depend on the intensity units", "[preprocess]") {
  // Stored as 1000 + 0.001 x I (organ 1000.1, background 1000, noise 0.004), the flood's former hair of 1e-4 of the
  // values (0.2) took in the background, which touched every face of the ROI, and the ROI grew 4 times to the whole
  // exam. An organ inside the ROI must not grow it, and one that reaches past it must grow it as for I.
  const CropOptions options{.margin_mm = 10.0, .max_growth_steps = 4};
  const Volume inside = box_organ({80, 64, 60}, {33, 24, 24}, {47, 36, 36});
  const Volume past = box_organ({80, 64, 60}, {5, 24, 24}, {80, 36, 36});
  const SeedSet seeds = one_organ({inside.grid.index_to_lps({40, 30, 30})});
  const IndexBox roi = seed_roi(inside.grid, seeds, options.margin_mm);
  for (const auto& [scale, offset] :
       std::vector<std::pair<double, double>>{{1, 0}, {0.001, 1000}, {100, -5e4}, {-1, 0}}) {
    INFO("scale " << scale << ", offset " << offset);
    int steps = -1;
    const IndexBox kept =
        grow_roi_to_organ(test::affine_intensities(inside, scale, offset), seeds, roi, options, &steps);
    CHECK(steps == 0);
    CHECK(kept.lo == roi.lo);
    CHECK(kept.hi == roi.hi);
    const IndexBox grown =
        grow_roi_to_organ(test::affine_intensities(past, scale, offset), seeds, roi, options, &steps);
    CHECK(steps == 3);
    CHECK(grown.lo == Index3{0, 20, 20});
    CHECK(grown.hi == Index3{80, 41, 41});
  }
}

TEST_CASE("grow_roi_to_organ covers the phantom's liver from a tight seed ROI", "[preprocess]") {
  const Phantom p = make_phantom();
  const Grid& g = p.exam.image.grid;
  SeedSet liver;
  for (const auto& organ : p.seeds)
    if (organ.organ == "liver") liver.push_back(organ);
  REQUIRE(liver.size() == 1);
  const CropOptions options{.margin_mm = 15.0, .max_growth_steps = 4};
  const IndexBox roi = seed_roi(g, liver, options.margin_mm);
  int steps = -1;
  const IndexBox grown = grow_roi_to_organ(p.exam.image, liver, roi, options, &steps);
  auto fraction_inside = [&](const IndexBox& b) {
    double in = 0.0, all = 0.0;
    for (std::int64_t k = 0; k < g.size[2]; ++k)
      for (std::int64_t j = 0; j < g.size[1]; ++j)
        for (std::int64_t i = 0; i < g.size[0]; ++i)
          if (p.liver.at(i, j, k)) {
            all += 1.0;
            in += (i >= b.lo[0] && i < b.hi[0] && j >= b.lo[1] && j < b.hi[1] && k >= b.lo[2] && k < b.hi[2]);
          }
    return in / all;
  };
  const double before = fraction_inside(roi), after = fraction_inside(grown);
  const double roi_share = double(crop(p.exam.image, grown).voxels.size()) / double(g.voxel_count());
  CAPTURE(steps, before, after, roi_share);
  CHECK(steps >= 1);
  CHECK(after >= 0.995);
  CHECK(after > before);
  CHECK(roi_share < 0.8);  // the estimate does not leak over the whole exam
}

namespace {

//! 40^3 1 mm volume: 0 for i < 20, 100 for i >= 20, Gaussian noise.
Volume noisy_step(double sigma) {
  Grid g;
  g.size = {40, 40, 40};
  Volume v(g);
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, sigma);
  for (std::int64_t k = 0; k < 40; ++k)
    for (std::int64_t j = 0; j < 40; ++j)
      for (std::int64_t i = 0; i < 40; ++i) v.at(i, j, k) = static_cast<float>((i >= 20 ? 100.0 : 0.0) + noise(rng));
  return v;
}

double flat_variance(const Volume& v) {  // i in [4, 14), j, k in [4, 36)
  double s = 0.0, s2 = 0.0, n = 0.0;
  for (std::int64_t k = 4; k < 36; ++k)
    for (std::int64_t j = 4; j < 36; ++j)
      for (std::int64_t i = 4; i < 14; ++i) {
        s += v.at(i, j, k);
        s2 += double(v.at(i, j, k)) * v.at(i, j, k);
        n += 1.0;
      }
  return s2 / n - (s / n) * (s / n);
}

//! 10-90 % rise distance (voxels) of the profile along i, averaged over the inner j, k.
double rise_distance(const Volume& v) {
  std::vector<double> p(40, 0.0);
  for (std::int64_t i = 0; i < 40; ++i) {
    for (std::int64_t k = 4; k < 36; ++k)
      for (std::int64_t j = 4; j < 36; ++j) p[i] += v.at(i, j, k);
    p[i] /= 32.0 * 32.0;
  }
  const double lo = p[10], hi = p[30];
  auto crossing = [&](double level) {
    for (int i = 10; i < 30; ++i)
      if (p[i] < level && p[i + 1] >= level) return i + (level - p[i]) / (p[i + 1] - p[i]);
    return -1.0;
  };
  return crossing(lo + 0.9 * (hi - lo)) - crossing(lo + 0.1 * (hi - lo));
}

}  // namespace

TEST_CASE("anisotropic smoothing removes noise and keeps a step edge sharp", "[preprocess]") {
  for (const SmoothMethod method :
       {SmoothMethod::PeronaMalik, SmoothMethod::CurvatureAnisotropic, SmoothMethod::GradientAnisotropic}) {
    Volume v = noisy_step(10.0);
    const double var_before = flat_variance(v);
    const double rise_before = rise_distance(v);
    const SmoothOptions options{.method = method};
    const SmoothReport r = smooth_anisotropic(v, options);
    const double var_after = flat_variance(v);
    const double rise_after = rise_distance(v);
    CAPTURE(int(method), var_before, var_after, rise_before, rise_after, r.mean_abs_change);
    CHECK(var_before / var_after > 3.0);
    CHECK(rise_after <= 2.0);
    CHECK(r.iterations == options.iterations);
    CHECK(r.time_step == Approx(options.time_step_rel * 1.0 / 16.0));
    CHECK(r.mean_abs_change > 1.0);
  }
  SECTION("method none leaves the volume alone") {
    Volume v = noisy_step(10.0);
    const std::vector<float> before = v.voxels;
    const SmoothReport r = smooth_anisotropic(v, {.method = SmoothMethod::None});
    CHECK(v.voxels == before);
    CHECK(r.iterations == 0);
  }
  SECTION("cancellation aborts the filter") {
    for (const SmoothMethod method :
         {SmoothMethod::PeronaMalik, SmoothMethod::CurvatureAnisotropic, SmoothMethod::GradientAnisotropic}) {
      Volume v = noisy_step(10.0);
      std::atomic<bool> cancel{false};
      const Progress p([&](double) { cancel = true; }, &cancel);
      CHECK_THROWS_AS(smooth_anisotropic(v, {.method = method, .iterations = 20}, p), Cancelled);
    }
  }
}

TEST_CASE("preprocess crops, resamples to isotropic voxels and smooths", "[preprocess]") {
  Grid g;
  g.size = {90, 80, 30};
  g.spacing_mm = {0.8, 0.8, 2.0};
  g.origin_mm = {-36.0, -32.0, 100.0};
  Exam exam;
  exam.image = Volume(g);
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 5.0f);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_lps({double(i), double(j), double(k)});
        const Vec3 c{0.0, 0.0, 130.0};
        const bool organ = norm(p - c) < 12.0;
        exam.image.at(i, j, k) = (organ ? 60.0f : -100.0f) + noise(rng);
      }
  const SeedSet seeds = one_organ({{0.0, 0.0, 130.0}, {3.0, -2.0, 128.0}});
  PreprocessOptions options;
  options.crop.margin_mm = 15.0;
  const PreprocessResult r = preprocess(exam, seeds, options);
  CHECK(r.spacing_mm == 0.8);
  CHECK(r.roi_growth_steps == 0);
  CHECK(r.volume.grid.spacing_mm == Vec3{0.8, 0.8, 0.8});
  const IndexBox expected = seed_roi(g, seeds, 15.0);
  CHECK(r.roi_in_exam.lo == expected.lo);
  CHECK(r.roi_in_exam.hi == expected.hi);
  // The work volume covers the ROI's outer box.
  const Grid roi_grid = crop(exam.image, r.roi_in_exam).grid;
  CHECK(r.volume.grid.size[0] == roi_grid.size[0]);
  CHECK(r.volume.grid.size[2] == std::llround(roi_grid.size[2] * 2.5));  // 2.0 / 0.8 per slice
  const Vec3 centre_roi =
      roi_grid.index_to_lps({(roi_grid.size[0] - 1) / 2.0, (roi_grid.size[1] - 1) / 2.0, (roi_grid.size[2] - 1) / 2.0});
  const Grid& w = r.volume.grid;
  const Vec3 centre_work = w.index_to_lps({(w.size[0] - 1) / 2.0, (w.size[1] - 1) / 2.0, (w.size[2] - 1) / 2.0});
  CHECK(norm(centre_work - centre_roi) < 1e-9);
  // The organ centre is bright in the work volume.
  const Vec3 c = w.lps_to_index({0.0, 0.0, 130.0});
  CHECK(sample_trilinear(r.volume, c) > 40.0f);
  CHECK(r.smooth.iterations == options.smooth.iterations);

  SECTION("no crop, no resampling, no smoothing: the exam itself") {
    PreprocessOptions off;
    off.crop.enabled = false;
    off.resample.enabled = false;
    off.smooth.method = SmoothMethod::None;
    const PreprocessResult same = preprocess(exam, seeds, off);
    CHECK(same.volume.voxels == exam.image.voxels);
    CHECK(same.roi_in_exam.hi == g.size);
  }
  SECTION("cancellation") {
    std::atomic<bool> cancel{true};
    CHECK_THROWS_AS(preprocess(exam, seeds, options, Progress([](double) {}, &cancel)), Cancelled);
    std::atomic<bool> later{false};
    std::atomic<int> calls{0};
    const Progress p(
        [&](double f) {
          if (f > 0.5 && ++calls == 1) later = true;
        },
        &later);
    CHECK_THROWS_AS(preprocess(exam, seeds, options, p), Cancelled);
  }
}

namespace {

struct Difference {
  double mean_abs = 0.0, max_abs = 0.0;
};

Difference difference(const Volume& a, const Volume& b) {
  Difference d;
  for (std::size_t v = 0; v < a.voxels.size(); ++v) {
    const double e = std::abs(double(a.voxels[v]) - double(b.voxels[v]));
    d.mean_abs += e;
    d.max_abs = std::max(d.max_abs, e);
  }
  d.mean_abs /= double(a.voxels.size());
  return d;
}

//! A 64^3 crop of the default phantom (0.9 x 0.9 x 2.5 mm, sigma 12 HU) around its first liver seed.
Volume phantom_slab() {
  const Phantom p = make_phantom();
  const Grid& g = p.exam.image.grid;
  Vec3 seed{};
  for (const auto& organ : p.seeds)
    if (organ.organ == "liver") seed = organ.points.front().lps_mm;
  const Vec3 c = g.lps_to_index(seed);
  IndexBox box;
  for (int a = 0; a < 3; ++a) {
    const std::int64_t size = std::min<std::int64_t>(64, g.size[a]);
    const std::int64_t lo = std::clamp<std::int64_t>(std::llround(c[a]) - size / 2, 0, g.size[a] - size);
    box.lo[a] = lo;
    box.hi[a] = lo + size;
  }
  return crop(p.exam.image, box);
}

}  // namespace

TEST_CASE("Perona-Malik diffusion matches ITK's gradient anisotropic diffusion", "[preprocess]") {
  const SmoothOptions psm_options{.method = SmoothMethod::PeronaMalik};
  const SmoothOptions itk_options{.method = SmoothMethod::GradientAnisotropic};
  for (const int which : {0, 1}) {
    const Volume input = which == 0 ? noisy_step(12.0) : phantom_slab();
    Volume mine = input, itk = input;
    const SmoothReport rm = smooth_anisotropic(mine, psm_options);
    const SmoothReport ri = smooth_anisotropic(itk, itk_options);
    const Difference d = difference(mine, itk);
    const double change = difference(mine, input).mean_abs;
    CAPTURE(which, d.mean_abs, d.max_abs, change, rm.mean_abs_change, ri.mean_abs_change);
    CHECK(rm.time_step == ri.time_step);
    CHECK(d.mean_abs < 0.01);  // against ~10 HU of noise removed
    CHECK(d.max_abs < 0.1);
    CHECK(rm.mean_abs_change == Approx(ri.mean_abs_change).epsilon(1e-3));
    CHECK(change > 3.0);
    WARN("Perona-Malik vs ITK gradient (" << (which == 0 ? "step 40^3" : "phantom 64^3") << "): mean |diff| "
                                          << d.mean_abs << " HU, max " << d.max_abs << " HU, mean change " << change
                                          << " HU");
  }
}

TEST_CASE("Perona-Malik diffusion keeps a constant volume exactly constant", "[preprocess]") {
  Grid g;
  g.size = {17, 12, 9};
  g.spacing_mm = {0.7, 0.9, 2.5};
  Volume v(g, 42.5f);
  const SmoothReport r = diffuse_perona_malik(v, {.iterations = 7});
  CHECK(std::all_of(v.voxels.begin(), v.voxels.end(), [](float x) { return x == 42.5f; }));
  CHECK(r.mean_abs_change == 0.0);
  CHECK(r.iterations == 7);
}

TEST_CASE("Perona-Malik diffusion does not depend on the thread count", "[preprocess]") {
  Grid g;
  g.size = {23, 19, 37};
  g.spacing_mm = {0.8, 0.8, 1.3};
  Volume in = random_volume(g, 3);
  for (std::int64_t k = 0; k < g.size[2]; ++k)  // an edge across the slabs
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) in.at(i, j, k) += (i + k > 25) ? 300.0f : 0.0f;
  const SmoothOptions options{.iterations = 4, .conductance = 0.8};
  Volume one = in, two = in, three = in, many = in;
  const SmoothReport r1 = diffuse_perona_malik_with_threads(one, options, 1);
  const SmoothReport r2 = diffuse_perona_malik_with_threads(two, options, 2);
  diffuse_perona_malik_with_threads(three, options, 3);
  diffuse_perona_malik_with_threads(many, options, 64);  // more threads than slices
  CHECK(one.voxels != in.voxels);
  CHECK(one.voxels == two.voxels);
  CHECK(one.voxels == three.voxels);
  CHECK(one.voxels == many.voxels);
  CHECK(r1.mean_abs_change == r2.mean_abs_change);
}

TEST_CASE("Perona-Malik diffusion is cancellable and checks its input", "[preprocess]") {
  Volume v = noisy_step(10.0);
  SECTION("cancelled before it starts") {
    std::atomic<bool> cancel{true};
    CHECK_THROWS_AS(diffuse_perona_malik(v, {}, Progress([](double) {}, &cancel)), Cancelled);
  }
  SECTION("cancelled after the first iteration") {
    std::atomic<bool> cancel{false};
    int reports = 0;
    const Progress p(
        [&](double) {
          ++reports;
          cancel = true;
        },
        &cancel);
    CHECK_THROWS_AS(diffuse_perona_malik(v, {.iterations = 20}, p), Cancelled);
    CHECK(reports == 1);
  }
  SECTION("invalid input") {
    CHECK_THROWS_AS(diffuse_perona_malik(v, {.conductance = 0.0}), InvalidInput);
    v.voxels.pop_back();
    CHECK_THROWS_AS(diffuse_perona_malik(v, {}), InvalidInput);
  }
}

namespace {

//! `box` of an image of size `size` in the storage order of test::reorder_axes(perm, reverse).
IndexBox restored_box(const IndexBox& box, const Index3& size, const std::array<int, 3>& perm,
                      const std::array<bool, 3>& reverse) {
  IndexBox out;
  for (int a = 0; a < 3; ++a) {
    const int p = perm[a];
    out.lo[a] = reverse[a] ? size[p] - box.hi[p] : box.lo[p];
    out.hi[a] = reverse[a] ? size[p] - box.lo[p] : box.hi[p];
  }
  return out;
}

//! A 1 x 1 x 2.5 mm exam with an organ whose edge ramps over 4 mm around a ball of `radius_mm` at `centre_lps`, on
//! a background of 20, with noise: block means at the edge fall anywhere in the flood's window.
Volume soft_ball(const Vec3& centre_lps, double radius_mm, std::uint32_t seed) {
  Grid g;
  g.size = {61, 53, 23};
  g.spacing_mm = {1.0, 1.0, 2.5};
  g.origin_mm = {-30.0, -26.0, -27.5};
  Volume v(g);
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, 3.0f);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const double d = norm(g.index_to_lps({double(i), double(j), double(k)}) - centre_lps) - radius_mm;
        const double t = std::clamp(0.5 - d / 4.0, 0.0, 1.0);
        v.at(i, j, k) = static_cast<float>(20.0 + 80.0 * t) + noise(rng);
      }
  return v;
}

}  // namespace

TEST_CASE("grow_roi_to_organ grows the same physical box whatever the storage order", "[preprocess]") {
  // The organ estimate's blocks used to start at the ROI's first voxel, so an exam stored as RAS had its partial block
  // at the other end, and its ROI could grow where the LPS one did not (the work grid's lattice through the slices
  // follows the ROI): 2 of these 24 balls with the old tiling (libstdc++'s random distributions). Now the blocks start
  // at the same physical face in every order. Each ball is also seeded half-way between voxel centres: with the
  // seed's voxel rounded in storage order instead of the blocks' direction, 2 of those 24 fail.
  struct Order {
    std::array<int, 3> perm;
    std::array<bool, 3> reverse;
  };
  const std::vector<Order> orders = {{{0, 1, 2}, {true, true, false}},
                                     {{0, 1, 2}, {true, false, false}},
                                     {{2, 0, 1}, {false, false, false}},
                                     {{2, 1, 0}, {true, false, true}}};
  const CropOptions options{.margin_mm = 4.0, .max_growth_steps = 4};
  int cases = 0, grown_cases = 0;
  auto check_orders = [&](const Volume& exam, const SeedSet& seeds) {
    const IndexBox roi = seed_roi(exam.grid, seeds, options.margin_mm);
    int steps = -1;
    const IndexBox ref = grow_roi_to_organ(exam, seeds, roi, options, &steps);
    ++cases;
    grown_cases += steps > 0;
    for (const Order& o : orders) {
      INFO("perm " << o.perm[0] << o.perm[1] << o.perm[2] << ", reversed " << o.reverse[0] << o.reverse[1]
                   << o.reverse[2]);
      const Volume stored = test::reorder_axes(exam, o.perm, o.reverse);
      const IndexBox got =
          grow_roi_to_organ(stored, seeds, restored_box(roi, exam.grid.size, o.perm, o.reverse), options);
      const IndexBox want = restored_box(ref, exam.grid.size, o.perm, o.reverse);
      CHECK(got.lo == want.lo);
      CHECK(got.hi == want.hi);
    }
  };
  // Soft-edged balls at sub-voxel offsets: their edge blocks' means fall anywhere in the window.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (std::uint32_t s = 0; s < 24; ++s) {
    INFO("soft ball " << s);
    // (One draw per statement: the order of evaluation of function arguments is unspecified.)
    const double x = u(rng), y = u(rng), z = u(rng);
    const double radius = 14.0 + u(rng);
    const double dx = u(rng), dy = u(rng);
    const Vec3 c{x, y, z};
    const Volume ball = soft_ball(c, radius, s);
    check_orders(ball, one_organ({c + Vec3{dx, dy, 0.0}}));
    // The same seed moved half-way between voxel centres on every axis: rounded the storage order's way, it would
    // take the voxel on one side in one order and on the other side in its mirror.
    Vec3 half = ball.grid.lps_to_index(c + Vec3{dx, dy, 0.0});
    for (double& v : half) v = std::floor(v) + 0.5;
    INFO("the seed half-way between voxel centres");
    check_orders(ball, one_organ({ball.grid.index_to_lps(half)}));
  }
  // The phantom's liver.
  const Phantom p = make_phantom();
  SeedSet liver;
  for (const auto& organ : p.seeds)
    if (organ.organ == "liver") liver.push_back(organ);
  check_orders(p.exam.image, liver);
  CAPTURE(cases, grown_cases);
  CHECK(grown_cases >= cases / 2);  // the growth is exercised
}
