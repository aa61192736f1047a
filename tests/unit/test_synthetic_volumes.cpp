// The synthetic fixture family (tests/support/synthetic_volumes.h): truth volumes against closed-form volumes, seeds
// inside the truth, intensity statistics (organ, background, noise, partial volume, inner structures), grids and
// determinism.
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>

#include "pipeline/errors.h"
#include "support/synthetic_volumes.h"
#include "support/test_support.h"

namespace {

using namespace psm;
using namespace psm::test;
namespace sv = psm::test::synthetic;
constexpr double kPi = 3.14159265358979323846;

double ball(double r) { return 4.0 / 3.0 * kPi * r * r * r; }
double cap(double r, double height) { return kPi * height * height * (3 * r - height) / 3.0; }

double rounded_box(const double (&core)[2][3], double rho) {
  const double a = core[1][0] - core[0][0], b = core[1][1] - core[0][1], c = core[1][2] - core[0][2];
  return a * b * c + 2 * (a * b + b * c + c * a) * rho + kPi * (a + b + c) * rho * rho + ball(rho);
}

//! Closed-form volume (mm^3) of each fixture's truth.
double analytic_volume_mm3(const std::string& name) {
  if (name == "sphere") return ball(sv::sphere_radius_mm);
  if (name == "ellipsoid")
    return 4.0 / 3.0 * kPi * sv::ellipsoid_axes_mm[0] * sv::ellipsoid_axes_mm[1] * sv::ellipsoid_axes_mm[2];
  if (name == "c_shape") {  // Pappus for the torus sector + two hemispherical ends
    const double r = sv::c_tube_radius_mm;
    return kPi * r * r * sv::c_arc_radius_mm * sv::c_arc_degrees * kPi / 180.0 + ball(r);
  }
  if (name == "l_shape") {
    // V(A) + V(B) - V(A n B), where A n B = B below y = 16 (A's top face): B's rounded end cap plus 10 mm of its
    // straight part (cross-section: a rounded rectangle).
    const double rho = sv::l_round_mm;
    const auto& B = sv::l_arm_b_core_mm;
    const double a = B[1][0] - B[0][0], c = B[1][2] - B[0][2];
    const double end_cap = a * c * rho + kPi * (a + c) * rho * rho / 2 + 2.0 / 3.0 * kPi * rho * rho * rho;
    const double section = a * c + 2 * rho * (a + c) + kPi * rho * rho;
    const double top_of_a = sv::l_arm_a_core_mm[1][1] + rho;
    return rounded_box(sv::l_arm_a_core_mm, rho) + rounded_box(B, rho) - (end_cap + (top_of_a - B[0][1]) * section);
  }
  if (name == "touching_balls") {
    const double r = sv::touching_radius_mm;
    return ball(r) - cap(r, r - 0.5 * sv::touching_distance_mm);
  }
  if (name == "protrusion") {
    // ball + cylinder (radius a, from the centre to r + L) - the cylinder's part inside the ball, which is
    // the integral of sqrt(r^2 - s^2) over the disc of radius a: 2 pi / 3 (r^3 - (r^2 - a^2)^(3/2)).
    const double r = sv::protrusion_ball_mm, a = sv::protrusion_radius_mm, len = r + sv::protrusion_length_mm;
    return ball(r) + kPi * a * a * len - 2.0 * kPi / 3.0 * (r * r * r - std::pow(r * r - a * a, 1.5));
  }
  if (name == "border_cut") {
    const double r = sv::border_ball_mm;
    return ball(r) - cap(r, r - sv::border_centre_depth_mm);
  }
  if (name == "vessels_cyst") return ball(sv::vc_ball_mm);
  FAIL("no analytic volume for " << name);
  return 0;
}

//! Fixtures built once per options: noise-free and default noise.
const std::vector<SyntheticVolume>& fixtures(bool noisy) {
  static const std::vector<SyntheticVolume> clean = make_all_synthetic_volumes({.noise_sigma = 0});
  static const std::vector<SyntheticVolume> noise = make_all_synthetic_volumes();
  return noisy ? noise : clean;
}

Index3 nearest_voxel(const Grid& g, const Vec3& lps) {
  const Vec3 c = g.lps_to_index(lps);
  return {std::llround(c[0]), std::llround(c[1]), std::llround(c[2])};
}

struct Stats {
  double mean = 0, sd = 0;
  std::int64_t n = 0;
};

template <class Pred>
Stats stats(const std::vector<float>& x, Pred&& keep) {
  double s = 0, s2 = 0;
  Stats r;
  for (std::size_t v = 0; v < x.size(); ++v)
    if (keep(v)) s += x[v], s2 += double(x[v]) * x[v], ++r.n;
  if (r.n == 0) return r;
  r.mean = s / double(r.n);
  r.sd = std::sqrt(std::max(0.0, s2 / double(r.n) - r.mean * r.mean));
  return r;
}

}  // namespace

TEST_CASE("synthetic: names, grids and options", "[synthetic]") {
  const std::vector<std::string> names = synthetic_volume_names();
  REQUIRE(names == std::vector<std::string>{"sphere", "ellipsoid", "c_shape", "l_shape", "touching_balls", "protrusion",
                                            "border_cut", "vessels_cyst"});
  const auto& all = fixtures(false);
  REQUIRE(all.size() == names.size());
  int oblique = 0;
  for (std::size_t f = 0; f < all.size(); ++f) {
    const SyntheticVolume& s = all[f];
    INFO(s.name);
    CHECK(s.name == names[f]);
    const Grid& g = s.volume.grid;
    CHECK(s.voxel_mm == 1.0);
    CHECK(g.spacing_mm == Vec3{1, 1, 1});
    CHECK_NOTHROW(validate_grid(g, "synthetic"));
    CHECK(s.truth.grid.size == g.size);
    CHECK(s.truth.grid.origin_mm == g.origin_mm);
    CHECK(s.truth.grid.direction == g.direction);
    CHECK(s.volume.voxels.size() == static_cast<std::size_t>(g.voxel_count()));
    for (int a = 0; a < 3; ++a) {
      CHECK(g.size[a] >= 32);
      CHECK(g.size[a] <= 96);
      CHECK(g.origin_mm[a] != std::round(g.origin_mm[a]));  // a non-trivial origin
    }
    if (g.direction != identity3()) ++oblique;
    if (s.name == "ellipsoid") CHECK(g.direction != identity3());
  }
  CHECK(oblique == 1);
  // coarser voxels: a smaller grid over the same extent
  const SyntheticVolume coarse = make_synthetic_volume("sphere", {.voxel_mm = 2.0});
  CHECK(coarse.voxel_mm == 2.0);
  CHECK(coarse.volume.grid.spacing_mm == Vec3{2, 2, 2});
  CHECK(coarse.volume.grid.size[0] == (all[0].volume.grid.size[0] + 1) / 2);
  CHECK_THROWS_AS(make_synthetic_volume("cube"), InvalidInput);
  CHECK_THROWS_WITH(make_synthetic_volume("cube"), Catch::Contains("sphere"));
  CHECK_THROWS_AS(make_synthetic_volume("sphere", {.voxel_mm = 0}), InvalidInput);
  CHECK_THROWS_AS(make_synthetic_volume("sphere", {.noise_sigma = -1}), InvalidInput);
  CHECK_THROWS_AS(make_synthetic_volume("sphere", {.supersampling = 0}), InvalidInput);
}

TEST_CASE("synthetic: truth volumes match the analytic volumes within 2 %", "[synthetic]") {
  for (const SyntheticVolume& s : fixtures(false)) {
    const double expected = analytic_volume_mm3(s.name);
    const double h3 = s.voxel_mm * s.voxel_mm * s.voxel_mm;
    const double got = static_cast<double>(test::count_set(s.truth)) * h3;
    INFO(s.name << ": truth " << got << " mm^3, analytic " << expected << " mm^3");
    CHECK(got == Approx(expected).epsilon(0.02));
    // The truth never touches the grid border, except where the organ is cut by it.
    const Grid& g = s.truth.grid;
    std::int64_t on_border = 0;
    for (std::int64_t k = 0; k < g.size[2]; ++k)
      for (std::int64_t j = 0; j < g.size[1]; ++j)
        for (std::int64_t i = 0; i < g.size[0]; ++i)
          if (s.truth.at(i, j, k) &&
              (i == 0 || j == 0 || k == 0 || i == g.size[0] - 1 || j == g.size[1] - 1 || k == g.size[2] - 1))
            ++on_border;
    if (s.name == "border_cut") {
      const double disc = kPi * (sv::border_ball_mm * sv::border_ball_mm -
                                 sv::border_centre_depth_mm * sv::border_centre_depth_mm);  // the cut face, mm^2
      CHECK(static_cast<double>(on_border) == Approx(disc).epsilon(0.05));
    } else {
      CHECK(on_border == 0);
    }
  }
}

TEST_CASE("synthetic: partial volume puts the 50 % level at the analytic surface", "[synthetic]") {
  // Noise-free organ-only fixtures: the intensity integral equals 100 x the analytic volume (sub-voxel accurate,
  // unlike the truth voxel count), values stay in [0, 100] and boundary voxels take intermediate values.
  for (const SyntheticVolume& s : fixtures(false)) {
    if (s.name == "touching_balls" || s.name == "vessels_cyst") continue;
    double integral = 0;
    std::int64_t partial = 0;
    float lo = 1e9f, hi = -1e9f;
    for (float v : s.volume.voxels) {
      integral += v / 100.0;
      lo = std::min(lo, v);
      hi = std::max(hi, v);
      partial += v > 5 && v < 95;
    }
    INFO(s.name);
    CHECK(integral * std::pow(s.voxel_mm, 3) == Approx(analytic_volume_mm3(s.name)).epsilon(0.005));
    CHECK(lo == 0.0f);
    CHECK(hi == 100.0f);
    CHECK(partial > 500);
  }
  // On the sphere: voxels whose centre lies on the surface are about half full; voxels whose cube is clear of it
  // are pure.
  const SyntheticVolume& s = fixtures(false)[0];
  const Grid& g = s.volume.grid;
  const Vec3 c = s.seeds_lps_mm[0];
  Stats at_surface;
  double sum = 0;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const double rho = norm(g.index_to_lps({double(i), double(j), double(k)}) - c);
        const float v = s.volume.at(i, j, k);
        if (rho < sv::sphere_radius_mm - 0.87) REQUIRE(v == 100.0f);
        if (rho > sv::sphere_radius_mm + 0.87) REQUIRE(v == 0.0f);
        if (std::abs(rho - sv::sphere_radius_mm) < 0.1) {
          CHECK(v > 30.0f);
          CHECK(v < 70.0f);
          sum += v;
          ++at_surface.n;
        }
      }
  REQUIRE(at_surface.n > 100);
  CHECK(sum / double(at_surface.n) == Approx(50.0).margin(3.0));
}

TEST_CASE("synthetic: seeds lie inside the truth, in parenchyma", "[synthetic]") {
  for (const SyntheticVolume& s : fixtures(false)) {
    INFO(s.name);
    const Grid& g = s.truth.grid;
    CHECK(!s.seeds_lps_mm.empty());
    if (s.name == "c_shape") CHECK(s.seeds_lps_mm.size() == 3);
    if (s.name == "l_shape") CHECK(s.seeds_lps_mm.size() == 2);
    for (const Vec3& p : s.seeds_lps_mm) {
      INFO("seed " << p[0] << ", " << p[1] << ", " << p[2]);
      REQUIRE(g.contains_index(g.lps_to_index(p)));
      const Index3 v = nearest_voxel(g, p);
      // the seed's voxel and all 26 neighbours are truth and noise-free organ (100)
      for (std::int64_t dk = -1; dk <= 1; ++dk)
        for (std::int64_t dj = -1; dj <= 1; ++dj)
          for (std::int64_t di = -1; di <= 1; ++di) {
            CHECK(s.truth.at(v[0] + di, v[1] + dj, v[2] + dk) == 1);
            CHECK(s.volume.at(v[0] + di, v[1] + dj, v[2] + dk) == sv::organ);
          }
      CHECK(sample_trilinear(s.volume, g.lps_to_index(p)) == Approx(100.0f));
    }
  }
  // one seed per arm of the L: the arms' far ends
  const SyntheticVolume& l = fixtures(false)[3];
  CHECK(norm(l.seeds_lps_mm[0] - l.seeds_lps_mm[1]) > 30);
  // touching balls: the seeds are all in the first ball (the truth), none in the second
  const SyntheticVolume& t = fixtures(false)[4];
  const double mid = t.seeds_lps_mm[0][0] + 0.5 * sv::touching_distance_mm;  // the first seed is the first centre
  for (const Vec3& p : t.seeds_lps_mm) CHECK(p[0] < mid - 10);
}

TEST_CASE("synthetic: intensity statistics", "[synthetic]") {
  const auto& clean = fixtures(false);
  const auto& noisy = fixtures(true);
  for (std::size_t f = 0; f < clean.size(); ++f) {
    const SyntheticVolume &c = clean[f], &n = noisy[f];
    INFO(c.name);
    REQUIRE(n.truth.voxels == c.truth.voxels);  // the noise does not move the truth
    const std::vector<float>& x = n.volume.voxels;
    const std::vector<float>& x0 = c.volume.voxels;
    const Stats organ = stats(x, [&](std::size_t v) { return x0[v] == sv::organ && c.truth.voxels[v]; });
    const Stats back = stats(x, [&](std::size_t v) { return x0[v] == sv::background && !c.truth.voxels[v]; });
    std::vector<float> residual(x.size());
    for (std::size_t v = 0; v < x.size(); ++v) residual[v] = x[v] - x0[v];
    const Stats noise = stats(residual, [](std::size_t) { return true; });
    CHECK(organ.n > 5000);
    CHECK(back.n > 20000);
    CHECK(organ.mean == Approx(100.0).margin(0.25));
    CHECK(organ.sd == Approx(5.0).epsilon(0.05));
    CHECK(back.mean == Approx(0.0).margin(0.1));
    CHECK(back.sd == Approx(5.0).epsilon(0.05));
    CHECK(noise.mean == Approx(0.0).margin(0.05));
    CHECK(noise.sd == Approx(5.0).epsilon(0.02));
  }
  // custom noise level
  const SyntheticVolume quiet = make_synthetic_volume("sphere", {.noise_sigma = 1.5});
  std::vector<float> residual(quiet.volume.voxels.size());
  for (std::size_t v = 0; v < residual.size(); ++v) residual[v] = quiet.volume.voxels[v] - clean[0].volume.voxels[v];
  CHECK(stats(residual, [](std::size_t) { return true; }).sd == Approx(1.5).epsilon(0.02));
}

TEST_CASE("synthetic: inner structures and the faint boundary", "[synthetic]") {
  const auto& clean = fixtures(false);
  const auto& noisy = fixtures(true);
  SECTION("touching balls: a slab of 70 on the mid-plane, truth up to it") {
    const SyntheticVolume &c = clean[4], &n = noisy[4];
    const Grid& g = c.volume.grid;
    const double mid = c.seeds_lps_mm[0][0] + 0.5 * sv::touching_distance_mm;
    const Stats slab = stats(n.volume.voxels, [&](std::size_t v) { return c.volume.voxels[v] == sv::faint_boundary; });
    CHECK(slab.n > 50);
    CHECK(slab.mean == Approx(70.0).margin(1.5));
    // every pure-70 voxel lies within the slab; the truth stays on the first ball's side of the mid-plane
    for (std::int64_t k = 0; k < g.size[2]; ++k)
      for (std::int64_t j = 0; j < g.size[1]; ++j)
        for (std::int64_t i = 0; i < g.size[0]; ++i) {
          const Vec3 p = g.index_to_lps({double(i), double(j), double(k)});
          if (c.volume.at(i, j, k) == sv::faint_boundary) REQUIRE(std::abs(p[0] - mid) <= 0.5 * sv::touching_slab_mm);
          if (c.truth.at(i, j, k)) REQUIRE(p[0] < mid + 0.5);
        }
    // the second ball is as bright as the first: the scene and the grid are mirror images about the mid-plane, so
    // there are as many pure organ voxels outside the truth as inside
    std::int64_t first = 0, second = 0;
    for (std::size_t v = 0; v < c.truth.voxels.size(); ++v)
      if (c.volume.voxels[v] == sv::organ) ++(c.truth.voxels[v] ? first : second);
    CHECK(first > 10000);
    CHECK(static_cast<double>(second) == Approx(static_cast<double>(first)).epsilon(0.01));
  }
  SECTION("vessels and cyst: brighter tube and darker ball inside the truth") {
    const SyntheticVolume &c = clean[7], &n = noisy[7];
    const Stats vessel = stats(n.volume.voxels, [&](std::size_t v) { return c.volume.voxels[v] == sv::vessel; });
    const Stats cyst = stats(n.volume.voxels, [&](std::size_t v) { return c.volume.voxels[v] == sv::cyst; });
    CHECK(vessel.mean == Approx(160.0).margin(0.5));
    CHECK(cyst.mean == Approx(40.0).margin(1.0));
    // pure cyst voxels: the ball of radius 5 shrunk by the half diagonal, roughly
    CHECK(cyst.n > 4.0 / 3.0 * kPi * std::pow(sv::vc_cyst_radius_mm - 0.87, 3) * 0.9);
    CHECK(cyst.n < 4.0 / 3.0 * kPi * std::pow(sv::vc_cyst_radius_mm, 3));
    // the vessel crosses the whole ball: pure voxels at least a chord's length of tube
    CHECK(vessel.n > kPi * std::pow(sv::vc_vessel_radius_mm - 0.87, 2) * 2 * 20);
    for (std::size_t v = 0; v < c.truth.voxels.size(); ++v) {
      if (c.volume.voxels[v] == sv::vessel || c.volume.voxels[v] == sv::cyst) REQUIRE(c.truth.voxels[v] == 1);
      REQUIRE(c.volume.voxels[v] >= 0.0f);
      REQUIRE(c.volume.voxels[v] <= 160.0f);
    }
  }
}

TEST_CASE("synthetic: deterministic", "[synthetic]") {
  for (const std::string& name : {std::string("c_shape"), std::string("vessels_cyst")}) {
    INFO(name);
    const SyntheticVolume a = make_synthetic_volume(name), b = make_synthetic_volume(name);
    REQUIRE(a.volume.voxels.size() == b.volume.voxels.size());
    CHECK(std::memcmp(a.volume.voxels.data(), b.volume.voxels.data(), a.volume.voxels.size() * sizeof(float)) == 0);
    CHECK(a.truth.voxels == b.truth.voxels);
    CHECK(a.seeds_lps_mm == b.seeds_lps_mm);
    const SyntheticVolume other = make_synthetic_volume(name, {.seed = 7});
    CHECK(other.truth.voxels == a.truth.voxels);
    CHECK(other.volume.voxels != a.volume.voxels);
  }
  // the default-noise family built earlier matches a fresh build
  const SyntheticVolume s = make_synthetic_volume("border_cut");
  CHECK(s.volume.voxels == fixtures(true)[6].volume.voxels);
}

// ---------------------------------------------------------------------------------------------- measurements [.bench]

TEST_CASE("synthetic: build times", "[synthetic_bench][.bench]") {
  using Clock = std::chrono::steady_clock;
  for (const std::string& name : synthetic_volume_names()) {
    const auto t0 = Clock::now();
    const SyntheticVolume s = make_synthetic_volume(name);
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    const Grid& g = s.volume.grid;
    WARN(name << ": " << g.size[0] << " x " << g.size[1] << " x " << g.size[2] << ", " << ms << " ms");
  }
}
