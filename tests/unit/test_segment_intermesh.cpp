// Inter-mesh crossing detection (METHOD.md §3 step 7) and mesh rasterisation / point-in-mesh (§4).
#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <iostream>
#include <numbers>
#include <random>
#include <tuple>

#include "pipeline/errors.h"
#include "stages/segment/intermesh.h"
#include "stages/segment/quad_sphere.h"
#include "stages/segment/rasterize.h"
#include "support/test_support.h"

using namespace psm;

namespace {

SurfaceMesh sphere_mesh(const QuadSphere& s, const Vec3& centre, double radius) {
  SurfaceMesh m;
  m.vertices_lps_mm = place_sphere(s, centre, radius);
  m.triangles = s.triangles;
  return m;
}

//! Axis-aligned box [lo, hi] as 12 outward triangles.
SurfaceMesh box_mesh(const Vec3& lo, const Vec3& hi) {
  SurfaceMesh m;
  for (int c = 0; c < 8; ++c)
    m.vertices_lps_mm.push_back({(c & 1) ? hi[0] : lo[0], (c & 2) ? hi[1] : lo[1], (c & 4) ? hi[2] : lo[2]});
  m.triangles = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                 {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
  return m;
}

std::int64_t count_label(const Mask& m, std::uint8_t label) {
  return std::count(m.voxels.begin(), m.voxels.end(), label);
}
std::int64_t count_nonzero(const Mask& m) {
  return m.voxels.size() - std::count(m.voxels.begin(), m.voxels.end(), std::uint8_t{0});
}

//! Grid of n^3 voxels centred on `centre` with the given spacing and direction.
Grid centred_grid(const Index3& n, const Vec3& spacing, const Mat3& dir, const Vec3& centre) {
  Grid g;
  g.size = n;
  g.spacing_mm = spacing;
  g.direction = dir;
  const Vec3 half{0.5 * (n[0] - 1) * spacing[0], 0.5 * (n[1] - 1) * spacing[1], 0.5 * (n[2] - 1) * spacing[2]};
  g.origin_mm = centre - mul(dir, half);
  return g;
}

double voxel_volume(const Grid& g) { return g.spacing_mm[0] * g.spacing_mm[1] * g.spacing_mm[2]; }

// ---- inter-mesh fixtures ----

struct Motion {
  std::int32_t organ = 0;
  std::vector<Vec3> before, after;
  std::vector<std::uint8_t> is_static;
};

std::vector<MeshMotion> views(const std::vector<Motion>& ms) {
  std::vector<MeshMotion> v;
  for (const auto& m : ms) v.push_back(MeshMotion{m.organ, m.before, m.after, {}, m.is_static});
  return v;
}

//! All-pairs reference of detect_intermesh_crossings (same test expression).
InterMeshResult all_pairs(const std::vector<Motion>& ms, double tau) {
  InterMeshResult r;
  r.newly_static.resize(ms.size());
  std::vector<std::vector<std::uint8_t>> marked(ms.size());
  for (std::size_t m = 0; m < ms.size(); ++m) marked[m].assign(ms[m].before.size(), 0);
  auto st = [&](std::size_t m, std::size_t v) { return !ms[m].is_static.empty() && ms[m].is_static[v] != 0; };
  for (std::size_t a = 0; a < ms.size(); ++a)
    for (std::size_t b = a + 1; b < ms.size(); ++b)
      for (std::size_t i = 0; i < ms[a].before.size(); ++i)
        for (std::size_t j = 0; j < ms[b].before.size(); ++j) {
          if (st(a, i) && st(b, j)) continue;
          const Vec3 d0 = ms[a].before[i] - ms[b].before[j], d1 = ms[a].after[i] - ms[b].after[j];
          const double n0 = norm(d0), n1 = norm(d1);
          const bool cross = n0 == 0 || n1 == 0 || dot(d1, d0) / (n1 * n0) <= tau;
          if (!cross) continue;
          ++r.crossing_pairs;
          if (!st(a, i)) marked[a][i] = 1;
          if (!st(b, j)) marked[b][j] = 1;
          if (ms[a].organ != ms[b].organ)
            r.contacts.push_back({static_cast<std::int32_t>(a), static_cast<std::int32_t>(i),
                                  static_cast<std::int32_t>(b), static_cast<std::int32_t>(j)});
        }
  for (std::size_t m = 0; m < ms.size(); ++m)
    for (std::size_t v = 0; v < marked[m].size(); ++v)
      if (marked[m][v]) r.newly_static[m].push_back({static_cast<std::int32_t>(v), ms[m].before[v]});
  std::sort(r.contacts.begin(), r.contacts.end(), [](const ContactPair& x, const ContactPair& y) {
    return std::tie(x.mesh_a, x.vertex_a, x.mesh_b, x.vertex_b) < std::tie(y.mesh_a, y.vertex_a, y.mesh_b, y.vertex_b);
  });
  return r;
}

void require_same(const InterMeshResult& x, const InterMeshResult& y) {
  REQUIRE(x.newly_static.size() == y.newly_static.size());
  for (std::size_t m = 0; m < x.newly_static.size(); ++m) {
    REQUIRE(x.newly_static[m].size() == y.newly_static[m].size());
    for (std::size_t k = 0; k < x.newly_static[m].size(); ++k) {
      REQUIRE(x.newly_static[m][k].vertex == y.newly_static[m][k].vertex);
      REQUIRE(x.newly_static[m][k].position_lps_mm == y.newly_static[m][k].position_lps_mm);
    }
  }
  REQUIRE(x.contacts == y.contacts);
  REQUIRE(x.crossing_pairs == y.crossing_pairs);
}

Motion translated_sphere(const QuadSphere& s, const Vec3& centre, double radius, const Vec3& step) {
  Motion m;
  m.before = place_sphere(s, centre, radius);
  for (const auto& p : m.before) m.after.push_back(p + step);
  return m;
}

}  // namespace

// ================================ rasterize ================================

TEST_CASE("rasterize: quad-sphere on a 1 mm grid matches the mesh volume and the ball", "[segment]") {
  const QuadSphere s = make_quad_sphere(32);
  const Vec3 c{0.31, -0.17, 0.42};
  const SurfaceMesh m = sphere_mesh(s, c, 20.0);
  const Grid g = centred_grid({48, 48, 48}, {1, 1, 1}, identity3(), {0, 0, 0});
  const Mask mask = rasterize_meshes({m}, g);
  const double raster = static_cast<double>(count_nonzero(mask)) * voxel_volume(g);
  const double mesh_v = enclosed_volume_mm3(m);
  const double ball = 4.0 / 3.0 * std::numbers::pi * 20.0 * 20.0 * 20.0;
  std::cout << "[rasterize] r=20 side=32 1mm: voxels " << raster << " mm3, mesh " << mesh_v << ", ball " << ball
            << ", raster/mesh-1 = " << raster / mesh_v - 1 << ", mesh/ball-1 = " << mesh_v / ball - 1 << "\n";
  CHECK(std::abs(raster / ball - 1) < 0.01);
  CHECK(std::abs(mesh_v / ball - 1) < 0.01);
  CHECK(std::abs(raster / mesh_v - 1) < 0.005);
  CHECK(mask.grid.size == g.size);
}

TEST_CASE("rasterize: anisotropic and oblique grids keep the mesh volume", "[segment]") {
  const QuadSphere s = make_quad_sphere(32);
  const Vec3 c{5.3, -2.1, 7.7};
  const SurfaceMesh m = sphere_mesh(s, c, 20.0);
  const double mesh_v = enclosed_volume_mm3(m);
  const Mat3 oblique = test::rotation({0.48, 0.6, 0.64}, 0.7);  // unit axis
  struct Case {
    const char* name;
    Grid grid;
  };
  const Case cases[] = {
      {"aniso 0.8x0.8x2.5", centred_grid({64, 64, 24}, {0.8, 0.8, 2.5}, identity3(), c)},
      {"oblique 1x1x1", centred_grid({56, 56, 56}, {1, 1, 1}, oblique, c + Vec3{0.2, 0.1, -0.3})},
      {"oblique aniso 0.7x0.9x2", centred_grid({72, 56, 28}, {0.7, 0.9, 2.0}, oblique, c)},
  };
  for (const auto& cs : cases) {
    const Mask mask = rasterize_meshes({m}, cs.grid);
    const double raster = static_cast<double>(count_nonzero(mask)) * voxel_volume(cs.grid);
    std::cout << "[rasterize] " << cs.name << ": raster/mesh-1 = " << raster / mesh_v - 1 << "\n";
    CHECK(std::abs(raster / mesh_v - 1) < 0.02);
  }
}

TEST_CASE("rasterize: a box with corners on voxel centres gives the exact count (tie-break)", "[segment]") {
  Grid g;
  g.size = {12, 10, 9};
  g.spacing_mm = {0.5, 0.5, 2.0};
  g.origin_mm = {-1.0, 2.0, -4.0};
  // index box [2, 7] x [3, 6] x [1, 5] -> (7-2) * (6-3) * (5-1) = 60 voxel centres
  const SurfaceMesh box = box_mesh(g.index_to_lps({2, 3, 1}), g.index_to_lps({7, 6, 5}));
  const Mask mask = rasterize_meshes({box}, g);
  CHECK(count_nonzero(mask) == 60);
  CHECK(mask.at(2, 3, 1) == 1);
  CHECK(mask.at(6, 5, 4) == 1);
  CHECK(mask.at(7, 5, 4) == 0);
  CHECK(mask.at(6, 6, 4) == 0);
  CHECK(mask.at(6, 5, 5) == 0);
  // Two boxes sharing a face on voxel centres: no voxel counted twice or lost.
  const SurfaceMesh left = box_mesh(g.index_to_lps({1, 1, 1}), g.index_to_lps({4, 8, 7}));
  const SurfaceMesh right = box_mesh(g.index_to_lps({4, 1, 1}), g.index_to_lps({9, 8, 7}));
  const Mask both = rasterize_meshes({left, right}, g, {.labels = {1, 2}});
  CHECK(count_label(both, 1) == 3 * 7 * 6);
  CHECK(count_label(both, 2) == 5 * 7 * 6);
  // Fully on the grid's edge: clipped, not wrapped.
  const SurfaceMesh big = box_mesh(g.index_to_lps({-3, -3, -3}), g.index_to_lps({30, 30, 30}));
  CHECK(count_nonzero(rasterize_meshes({big}, g)) == g.voxel_count());
}

TEST_CASE("rasterize: two disjoint meshes, labels, fill rules and threads", "[segment]") {
  const QuadSphere s = make_quad_sphere(16);
  const SurfaceMesh a = sphere_mesh(s, {-12, 0, 0}, 9.0), b = sphere_mesh(s, {12, 1, 0}, 7.0);
  const Grid g = centred_grid({60, 30, 30}, {0.8, 0.8, 0.8}, test::rotation({0, 0.6, 0.8}, 0.3), {0, 0, 0});
  const Mask ma = rasterize_meshes({a}, g), mb = rasterize_meshes({b}, g);
  const Mask both = rasterize_meshes({a, b}, g, {.labels = {3, 7}, .threads = 1});
  CHECK(count_label(both, 3) == count_nonzero(ma));
  CHECK(count_label(both, 7) == count_nonzero(mb));
  CHECK(count_nonzero(both) == count_nonzero(ma) + count_nonzero(mb));
  const Mask nz = rasterize_meshes({a, b}, g, {.labels = {3, 7}, .fill_rule = FillRule::NonZero, .threads = 1});
  CHECK(nz.voxels == both.voxels);
  for (int t : {2, 3}) {
    const Mask mt = rasterize_meshes({a, b}, g, {.labels = {3, 7}, .threads = t});
    CHECK(mt.voxels == both.voxels);
  }
  CHECK_THROWS_AS(rasterize_meshes({a, b}, g, {.labels = {1}}), InvalidInput);
  CHECK_THROWS_AS(rasterize_meshes({a}, g, {.labels = {0}}), InvalidInput);
  SurfaceMesh bad = a;
  bad.triangles[0][1] = static_cast<std::int32_t>(bad.vertices_lps_mm.size());
  CHECK_THROWS_AS(rasterize_meshes({bad}, g), InvalidInput);
}

TEST_CASE("rasterize: point_inside agrees with the raster at random voxel centres", "[segment]") {
  const QuadSphere s = make_quad_sphere(16);
  SurfaceMesh m = sphere_mesh(s, {1.1, -0.4, 2.3}, 10.0);
  // Dent the sphere so the test is not a convex special case.
  for (auto& p : m.vertices_lps_mm)
    if (p[2] > 6.0) p[2] = 6.0 - 0.5 * (p[2] - 6.0);
  const Grid g = centred_grid({30, 28, 14}, {0.9, 0.8, 1.7}, test::rotation({0.6, 0.0, 0.8}, -0.4), {1, 0, 2});
  const Mask mask = rasterize_meshes({m}, g);
  std::mt19937 rng(7);
  int disagreements = 0, inside = 0;
  for (int n = 0; n < 3000; ++n) {
    const std::int64_t i = rng() % g.size[0], j = rng() % g.size[1], k = rng() % g.size[2];
    const bool pin = point_inside(m, g.index_to_lps({double(i), double(j), double(k)}));
    inside += pin;
    disagreements += pin != (mask.at(i, j, k) != 0);
  }
  std::cout << "[rasterize] point_inside: " << inside << " of 3000 inside, " << disagreements << " disagreements\n";
  CHECK(disagreements == 0);
  CHECK(inside > 300);
  CHECK(point_inside(m, {1.1, -0.4, 2.3}));
  CHECK_FALSE(point_inside(m, {30, 0, 0}));
}

TEST_CASE("rasterize: timing, side-64 sphere of radius 80 mm on 512x512x200 at 0.7x0.7x1.5 mm", "[segment]") {
  const QuadSphere s = make_quad_sphere(64);
  const SurfaceMesh m = sphere_mesh(s, {3.3, -7.1, 10.2}, 80.0);
  const Grid g = centred_grid({512, 512, 200}, {0.7, 0.7, 1.5}, identity3(), {0, 0, 0});
  {
    const auto t0 = std::chrono::steady_clock::now();
    const Mask empty(g, 0);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::cout << "[rasterize] timing: allocating the empty " << empty.voxels.size() << "-voxel mask alone: " << ms
              << " ms\n";
  }
  for (int t : {1, 2}) {
    const auto t0 = std::chrono::steady_clock::now();
    const Mask mask = rasterize_meshes({m}, g, {.labels = {}, .threads = t});
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    const double raster = static_cast<double>(count_nonzero(mask)) * voxel_volume(g);
    std::cout << "[rasterize] timing: " << s.triangles.size() << " triangles, " << g.voxel_count()
              << " voxels, threads " << t << ": " << ms
              << " ms, raster/mesh-1 = " << raster / enclosed_volume_mm3(m) - 1 << "\n";
  }
}

// ================================ inter-mesh ================================

TEST_CASE("intermesh: spheres moving into each other become static where they crossed", "[segment]") {
  const QuadSphere s = make_quad_sphere(16);
  const double r = 10.0;
  std::vector<Motion> ms = {translated_sphere(s, {-11.5, 0, 0}, r, {6, 0.3, 0}),
                            translated_sphere(s, {11.5, 0.5, 0.2}, r, {-6, 0, 0})};
  const InterMeshResult res = detect_intermesh_crossings(views(ms));
  std::cout << "[intermesh] crossing spheres: static A " << res.newly_static[0].size() << ", B "
            << res.newly_static[1].size() << ", candidates " << res.candidate_pairs << ", crossings "
            << res.crossing_pairs << "\n";
  REQUIRE(res.newly_static[0].size() > 0);
  REQUIRE(res.newly_static[1].size() > 0);
  CHECK(res.mesh_pairs_tested == 1);
  CHECK(res.contacts.empty());  // same organ
  CHECK(res.newly_static_count == static_cast<std::int64_t>(res.newly_static[0].size() + res.newly_static[1].size()));

  // Every vertex that ended inside the other mesh was caught.
  SurfaceMesh A_after{"", ms[0].after, s.triangles}, B_after{"", ms[1].after, s.triangles};
  std::vector<std::uint8_t> sa(ms[0].after.size(), 0), sb(ms[1].after.size(), 0);
  for (const auto& v : res.newly_static[0]) sa[v.vertex] = 1;
  for (const auto& v : res.newly_static[1]) sb[v.vertex] = 1;
  for (std::size_t v = 0; v < ms[0].after.size(); ++v)
    if (point_inside(B_after, ms[0].after[v])) CHECK(sa[v] == 1);
  for (std::size_t v = 0; v < ms[1].after.size(); ++v)
    if (point_inside(A_after, ms[1].after[v])) CHECK(sb[v] == 1);

  // Restore the static vertices: no vertex of a crossing pair lies inside the other (restored) mesh.
  SurfaceMesh A = A_after, B = B_after;
  for (const auto& v : res.newly_static[0]) A.vertices_lps_mm[v.vertex] = v.position_lps_mm;
  for (const auto& v : res.newly_static[1]) B.vertices_lps_mm[v.vertex] = v.position_lps_mm;
  int inside_static = 0, inside_any = 0;
  for (std::size_t v = 0; v < A.vertices_lps_mm.size(); ++v) {
    const bool in = point_inside(B, A.vertices_lps_mm[v]);
    inside_static += in && sa[v];
    inside_any += in;
  }
  for (std::size_t v = 0; v < B.vertices_lps_mm.size(); ++v) {
    const bool in = point_inside(A, B.vertices_lps_mm[v]);
    inside_static += in && sb[v];
    inside_any += in;
  }
  std::cout << "[intermesh] after restoring: static vertices inside the other mesh " << inside_static << ", any vertex "
            << inside_any << "\n";
  CHECK(inside_static == 0);

  // Next iteration: the static vertices stay put; nothing new is reported for them.
  Motion a2 = ms[0], b2 = ms[1];
  a2.before = a2.after = A.vertices_lps_mm;
  b2.before = b2.after = B.vertices_lps_mm;
  a2.is_static = sa;
  b2.is_static = sb;
  const InterMeshResult res2 = detect_intermesh_crossings(views({a2, b2}));
  for (const auto& v : res2.newly_static[0]) CHECK(sa[v.vertex] == 0);
  for (const auto& v : res2.newly_static[1]) CHECK(sb[v.vertex] == 0);
}

TEST_CASE("intermesh: spheres moving apart, or far apart, give nothing", "[segment]") {
  const QuadSphere s = make_quad_sphere(12);
  const std::vector<Motion> apart = {translated_sphere(s, {-10.5, 0, 0}, 10, {-3, 0, 0}),
                                     translated_sphere(s, {10.5, 0, 0}, 10, {3, 0, 0})};
  const InterMeshResult r1 = detect_intermesh_crossings(views(apart));
  CHECK(r1.newly_static_count == 0);
  CHECK(r1.crossing_pairs == 0);
  const std::vector<Motion> far = {translated_sphere(s, {-50, 0, 0}, 10, {1, 0, 0}),
                                   translated_sphere(s, {50, 0, 0}, 10, {-1, 0, 0})};
  const InterMeshResult r2 = detect_intermesh_crossings(views(far));
  CHECK(r2.mesh_pairs_tested == 0);
  CHECK(r2.candidate_pairs == 0);
}

TEST_CASE("intermesh: tau threshold", "[segment]") {
  // Vertex a stays at the origin; b moves from (1,0,0) to angle theta: dot of the unit differences = cos(theta).
  auto run = [](double theta_deg, double tau) {
    const double th = theta_deg * std::numbers::pi / 180;
    std::vector<Motion> ms(2);
    ms[0].before = ms[0].after = {{0, 0, 0}};
    ms[1].before = {{1, 0, 0}};
    ms[1].after = {{std::cos(th), std::sin(th), 0}};
    return detect_intermesh_crossings(views(ms), {.tau = tau}).newly_static_count;
  };
  CHECK(run(80, 0.0) == 0);
  CHECK(run(100, 0.0) == 2);
  CHECK(run(100, -0.5) == 0);
  CHECK(run(150, -0.5) == 2);
  CHECK(run(150, -1.0) == 0);
  CHECK(run(180, -1.0) == 2);
  // Monotone in tau on the sphere fixture.
  const QuadSphere s = make_quad_sphere(12);
  const std::vector<Motion> ms = {translated_sphere(s, {-10.5, 0, 0}, 10, {5, 0, 0}),
                                  translated_sphere(s, {10.5, 0, 0}, 10, {-5, 0, 0})};
  std::int64_t prev = -1;
  for (double tau : {-1.0, -0.9, -0.5, -0.2, 0.0}) {
    const auto n = detect_intermesh_crossings(views(ms), {.tau = tau}).newly_static_count;
    CHECK(n >= prev);
    prev = n;
  }
  CHECK(prev > 0);
  CHECK_THROWS_AS(detect_intermesh_crossings(views(ms), {.tau = 0.4}), InvalidInput);
  CHECK_THROWS_AS(detect_intermesh_crossings(views(ms), {.tau = -1.5}), InvalidInput);
  std::vector<Motion> bad = ms;
  bad[1].after.pop_back();
  CHECK_THROWS_AS(detect_intermesh_crossings(views(bad)), InvalidInput);
}

TEST_CASE("intermesh: contacts between organs are recorded, handling is the same", "[segment]") {
  const QuadSphere s = make_quad_sphere(12);
  std::vector<Motion> ms = {translated_sphere(s, {-21, 0, 0}, 10, {3, 0, 0}),
                            translated_sphere(s, {0, 0, 0}, 10, {0, 0, 0}),
                            translated_sphere(s, {21, 0, 0}, 10, {-3, 0, 0})};
  ms[0].organ = 1;
  ms[1].organ = 1;
  ms[2].organ = 2;  // e.g. liver, liver, spleen
  const InterMeshResult r = detect_intermesh_crossings(views(ms));
  REQUIRE(!r.contacts.empty());
  for (const auto& c : r.contacts) {
    CHECK(c.mesh_a == 1);
    CHECK(c.mesh_b == 2);
  }
  CHECK(r.newly_static[0].size() > 0);  // same-organ crossing still makes static vertices
  for (auto& m : ms) m.organ = 0;
  const InterMeshResult same = detect_intermesh_crossings(views(ms));
  CHECK(same.contacts.empty());
  CHECK(same.newly_static_count == r.newly_static_count);
  CHECK(same.crossing_pairs == r.crossing_pairs);
}

TEST_CASE("intermesh: hash grid equals all pairs on random fixtures, any thread count", "[segment]") {
  std::mt19937 rng(12345);
  std::uniform_real_distribution<double> U(-1, 1);
  std::int64_t total_crossings = 0, total_contacts = 0;
  for (int fixture = 0; fixture < 12; ++fixture) {
    const int meshes = 2 + fixture % 3;
    const double spread = 5.0 + fixture;      // mm
    const double step = 0.3 + 0.4 * fixture;  // mm, max per-axis step
    std::vector<Motion> ms(meshes);
    for (int m = 0; m < meshes; ++m) {
      ms[m].organ = static_cast<std::int32_t>(rng() % 2);
      const Vec3 c{U(rng) * spread * 0.5, U(rng) * spread * 0.5, U(rng) * spread * 0.5};
      const int n = 150 + static_cast<int>(rng() % 150);
      for (int v = 0; v < n; ++v) {
        const Vec3 p = c + Vec3{U(rng) * spread, U(rng) * spread, U(rng) * spread};
        ms[m].before.push_back(p);
        ms[m].after.push_back(p + step * Vec3{U(rng), U(rng), U(rng)});
      }
      if (fixture % 2) {
        ms[m].is_static.resize(n);
        for (auto& f : ms[m].is_static) f = (rng() % 5) == 0;
      }
    }
    const double tau = -0.5 * (fixture % 3) / 2.0;
    const InterMeshResult ref = all_pairs(ms, tau);
    const InterMeshResult h1 = detect_intermesh_crossings(views(ms), {.tau = tau, .threads = 1});
    const InterMeshResult h2 = detect_intermesh_crossings(views(ms), {.tau = tau, .threads = 2});
    require_same(h1, ref);
    require_same(h2, h1);
    CHECK(h2.candidate_pairs == h1.candidate_pairs);
    total_crossings += ref.crossing_pairs;
    total_contacts += static_cast<std::int64_t>(ref.contacts.size());
  }
  std::cout << "[intermesh] random fixtures: " << total_crossings << " crossing pairs, " << total_contacts
            << " contacts\n";
  CHECK(total_crossings > 100);
  CHECK(total_contacts > 0);
  // A larger fixture: two side-32 spheres, 1 vs 2 threads.
  const QuadSphere s = make_quad_sphere(32);
  const std::vector<Motion> ms = {translated_sphere(s, {-20.5, 0, 0}, 20, {2, 0.1, 0}),
                                  translated_sphere(s, {20.5, 0.3, 0}, 20, {-2, 0, 0.1})};
  const auto t0 = std::chrono::steady_clock::now();
  const InterMeshResult r1 = detect_intermesh_crossings(views(ms), {.threads = 1});
  const double ms1 = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  const InterMeshResult r2 = detect_intermesh_crossings(views(ms), {.threads = 2});
  require_same(r1, r2);
  std::cout << "[intermesh] side 32 pair (2 x " << ms[0].before.size() << " vertices): " << ms1 << " ms, candidates "
            << r1.candidate_pairs << ", static " << r1.newly_static_count << "\n";
}
