// Surface validation (stages/validate): clean fixtures with hand-derived invariants (counts, Euler characteristic,
// analytic volume bounds), known-bad meshes each caught by its field and by problems(), self-intersections checked
// against CGAL's Surface_mesh PMP (tests/support/cgal_oracle.h), surface distances with analytic bounds.
#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <ctime>
#include <iostream>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <sstream>

#include "pipeline/errors.h"
#include "stages/validate/surface_dihedral.h"
#include "stages/validate/surface_distance.h"
#include "stages/validate/surface_validation.h"
#include "support/cgal_oracle.h"

using namespace psm;

namespace {

using Tri = std::array<std::int32_t, 3>;

//! Orients every face so its normal points away from `inside_of(face centroid)` (correct for convex / star shapes).
template <class InsideFn>
void orient_outward(SurfaceMesh& m, InsideFn inside_of) {
  for (Tri& t : m.triangles) {
    const Vec3 &a = m.vertices_lps_mm[t[0]], &b = m.vertices_lps_mm[t[1]], &c = m.vertices_lps_mm[t[2]];
    const Vec3 centroid = (1.0 / 3.0) * (a + b + c);
    if (dot(cross(b - a, c - a), centroid - inside_of(centroid)) < 0) std::swap(t[1], t[2]);
  }
}

//! Axis-aligned cube [o, o + s]^3, each square split into two triangles: 8 V, 18 E, 12 F.
SurfaceMesh cube(const Vec3& o = {0, 0, 0}, double s = 1.0) {
  SurfaceMesh m;
  for (int i = 0; i < 8; ++i)
    m.vertices_lps_mm.push_back(o + s * Vec3{double(i & 1), double((i >> 1) & 1), double(i >> 2)});
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int u = 1 << ((axis + 1) % 3), w = 1 << ((axis + 2) % 3), base = side << axis;
      const std::int32_t q[4] = {base, base + u, base + u + w, base + w};  // cyclic order
      m.triangles.push_back({q[0], q[1], q[2]});
      m.triangles.push_back({q[0], q[2], q[3]});
    }
  const Vec3 centre = o + Vec3{s / 2, s / 2, s / 2};
  orient_outward(m, [&](const Vec3&) { return centre; });
  return m;
}

//! Icosahedron subdivided `levels` times (midpoints projected onto the sphere): 20 * 4^levels faces.
SurfaceMesh icosphere(int levels, double radius = 1.0, const Vec3& centre = {0, 0, 0}) {
  const double p = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Vec3> v = {{-1, p, 0},  {1, p, 0},  {-1, -p, 0}, {1, -p, 0}, {0, -1, p},  {0, 1, p},
                         {0, -1, -p}, {0, 1, -p}, {p, 0, -1},  {p, 0, 1},  {-p, 0, -1}, {-p, 0, 1}};
  std::vector<Tri> f = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                        {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                        {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (Vec3& x : v) x = (1.0 / norm(x)) * x;
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<std::int32_t, std::int32_t>, std::int32_t> mid;
    auto midpoint = [&](std::int32_t a, std::int32_t b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      const Vec3 x = 0.5 * (v[a] + v[b]);
      v.push_back((1.0 / norm(x)) * x);
      return mid[key] = static_cast<std::int32_t>(v.size() - 1);
    };
    std::vector<Tri> g;
    for (const Tri& t : f) {
      const std::int32_t a = midpoint(t[0], t[1]), b = midpoint(t[1], t[2]), c = midpoint(t[2], t[0]);
      g.insert(g.end(), {{t[0], a, c}, {t[1], b, a}, {t[2], c, b}, {a, b, c}});
    }
    f.swap(g);
  }
  SurfaceMesh m{"sphere", {}, f};
  for (const Vec3& x : v) m.vertices_lps_mm.push_back(centre + radius * x);
  orient_outward(m, [&](const Vec3&) { return centre; });
  return m;
}

//! Torus (R, r) on an n x k grid: V = nk, E = 3nk, F = 2nk, chi = 0.
SurfaceMesh torus(int n, int k, double R, double r) {
  SurfaceMesh m;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < k; ++j) {
      const double u = 2 * std::numbers::pi * i / n, w = 2 * std::numbers::pi * j / k;
      m.vertices_lps_mm.push_back(
          {(R + r * std::cos(w)) * std::cos(u), (R + r * std::cos(w)) * std::sin(u), r * std::sin(w)});
    }
  auto id = [&](int i, int j) { return static_cast<std::int32_t>((i % n) * k + (j % k)); };
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < k; ++j) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  // Outward = away from the nearest point of the core circle.
  orient_outward(m, [&](const Vec3& c) {
    const double l = std::hypot(c[0], c[1]);
    return Vec3{R * c[0] / l, R * c[1] / l, 0};
  });
  return m;
}

//! Concatenation (vertex indices of b shifted).
SurfaceMesh merged(const SurfaceMesh& a, const SurfaceMesh& b) {
  SurfaceMesh m = a;
  const auto off = static_cast<std::int32_t>(a.vertices_lps_mm.size());
  m.vertices_lps_mm.insert(m.vertices_lps_mm.end(), b.vertices_lps_mm.begin(), b.vertices_lps_mm.end());
  for (const Tri& t : b.triangles) m.triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
  return m;
}

bool mentions(const SurfaceValidationReport& r, const std::string& text) {
  for (const std::string& p : r.problems())
    if (p.find(text) != std::string::npos) return true;
  return false;
}

//! The fixture as the oracle's arrays.
std::vector<std::pair<std::int32_t, std::int32_t>> oracle_pairs(const SurfaceMesh& m) {
  return test::cgal_self_intersecting_pairs(m.vertices_lps_mm, m.triangles);
}
std::vector<std::pair<std::int32_t, std::int32_t>> our_pairs(const SurfaceMesh& m, SelfIntersectionMethod method) {
  return find_surface_self_intersections(m, analyze_topology(m), method).pairs;
}

//! Distance from the origin to the nearest face plane (the polyhedron contains that ball).
double inscribed_radius(const SurfaceMesh& m) {
  double r = std::numeric_limits<double>::infinity();
  for (const Tri& t : m.triangles) {
    const Vec3 &a = m.vertices_lps_mm[t[0]], &b = m.vertices_lps_mm[t[1]], &c = m.vertices_lps_mm[t[2]];
    const Vec3 n = cross(b - a, c - a);
    r = std::min(r, std::abs(dot(n, a)) / norm(n));
  }
  return r;
}

}  // namespace

TEST_CASE("clean cube: exact counts, volume, area, angles, edges", "[validate]") {
  const SurfaceMesh m = cube({10, -5, 3}, 2.0);
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.vertices == 8);
  CHECK(r.triangles == 12);
  CHECK(r.edges == 18);
  CHECK(r.closed());
  CHECK(r.manifold());
  CHECK(r.watertight());
  CHECK(r.valid_organ_surface());
  CHECK(r.problems().empty());
  CHECK(r.components == 1);
  CHECK(r.genus == 0);
  CHECK(r.outward);
  CHECK(r.self_intersecting_pairs == 0);
  CHECK(r.volume_mm3 == Approx(8.0).epsilon(1e-12));
  CHECK(r.area_mm2 == Approx(24.0).epsilon(1e-12));
  CHECK(r.min_angle_deg == Approx(45.0));
  CHECK(r.max_angle_deg == Approx(90.0));
  CHECK(r.min_edge_mm == Approx(2.0));
  CHECK(r.max_edge_mm == Approx(2.0 * std::sqrt(2.0)));
  CHECK(r.mean_edge_mm == Approx((12 * 2.0 + 6 * 2.0 * std::sqrt(2.0)) / 18));
  CHECK(test::cgal_self_intersecting_pairs(m.vertices_lps_mm, m.triangles).empty());
}

TEST_CASE("clean icospheres: genus 0, volume between the inscribed and circumscribed balls", "[validate]") {
  for (int level = 0; level <= 3; ++level) {
    const double radius = 7.5;
    const SurfaceMesh m = icosphere(level, radius, {1, 2, 3});
    const SurfaceValidationReport r = validate_surface(m);
    const std::int64_t F = 20 * (std::int64_t(1) << (2 * level));
    CAPTURE(level);
    CHECK(r.triangles == F);
    CHECK(r.edges == 3 * F / 2);
    CHECK(r.vertices == F / 2 + 2);
    CHECK(r.valid_organ_surface());
    CHECK(r.genus == 0);
    CHECK(r.component_reports.at(0).genus == 0);
    SurfaceMesh centred = m;
    for (Vec3& v : centred.vertices_lps_mm) v = v - Vec3{1, 2, 3};
    const double r_in = inscribed_radius(centred);
    CHECK(r.volume_mm3 < 4.0 / 3.0 * std::numbers::pi * std::pow(radius, 3));
    CHECK(r.volume_mm3 > 4.0 / 3.0 * std::numbers::pi * std::pow(r_in, 3));
    CHECK(oracle_pairs(m).empty());
  }
  // The regular icosahedron (level 0) exactly: edge a = 4 R / sqrt(10 + 2 sqrt 5), V = 5/12 (3 + sqrt 5) a^3.
  const SurfaceValidationReport r = validate_surface(icosphere(0, 1.0));
  const double a = 4.0 / std::sqrt(10 + 2 * std::sqrt(5.0));
  CHECK(r.volume_mm3 == Approx(5.0 / 12.0 * (3 + std::sqrt(5.0)) * a * a * a).epsilon(1e-12));
  CHECK(r.area_mm2 == Approx(5 * std::sqrt(3.0) * a * a).epsilon(1e-12));
  CHECK(r.min_angle_deg == Approx(60.0));
  CHECK(r.max_angle_deg == Approx(60.0));
  CHECK(r.min_edge_mm == Approx(a));
  CHECK(r.max_edge_mm == Approx(a));
}

TEST_CASE("torus has genus 1 and is not a valid organ surface", "[validate]") {
  const SurfaceMesh m = torus(24, 12, 10.0, 3.0);
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.edges == 3 * 24 * 12);
  CHECK(r.watertight());
  CHECK(r.outward);
  CHECK(r.genus == 1);
  CHECK(r.component_reports.at(0).genus == 1);
  CHECK_FALSE(r.valid_organ_surface());
  CHECK(mentions(r, "genus 1"));
  // Inscribed polyhedron: a bit less than 2 pi^2 R r^2.
  CHECK(r.volume_mm3 < 2 * std::numbers::pi * std::numbers::pi * 10.0 * 9.0);
  CHECK(r.volume_mm3 > 0.9 * 2 * std::numbers::pi * std::numbers::pi * 10.0 * 9.0);
  CHECK(oracle_pairs(m).empty());
}

TEST_CASE("two disjoint cubes: two components", "[validate]") {
  const SurfaceValidationReport r = validate_surface(merged(cube(), cube({3, 0, 0}, 2.0)));
  CHECK(r.components == 2);
  REQUIRE(r.component_reports.size() == 2);
  CHECK(r.component_reports[0].faces == 12);
  CHECK(r.component_reports[0].volume_mm3 == Approx(1.0));  // equal face counts: the first face's component first
  CHECK(r.component_reports[1].volume_mm3 == Approx(8.0));
  CHECK(r.genus == 0);
  CHECK(r.watertight());
  CHECK_FALSE(r.valid_organ_surface());
  CHECK(mentions(r, "2 components"));
  CHECK(r.volume_mm3 == Approx(9.0));
}

TEST_CASE("a removed face is a hole of 3 boundary edges", "[validate]") {
  SurfaceMesh m = icosphere(2);
  m.triangles.erase(m.triangles.begin() + 17);
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.boundary_edges == 3);
  CHECK(r.boundary_loops == 1);
  CHECK_FALSE(r.closed());
  CHECK(r.manifold());
  CHECK(r.genus == -1);
  CHECK_FALSE(r.watertight());
  CHECK(r.self_intersecting_pairs == 0);
  CHECK(mentions(r, "3 boundary edges in 1 hole"));
  // Two separate holes.
  m.triangles.erase(m.triangles.begin() + 200);
  const SurfaceValidationReport r2 = validate_surface(m);
  CHECK(r2.boundary_edges == 6);
  CHECK(r2.boundary_loops == 2);
  CHECK(mentions(r2, "6 boundary edges in 2 holes"));
}

TEST_CASE("one flipped face: three inconsistently oriented edges", "[validate]") {
  SurfaceMesh m = icosphere(2);
  std::swap(m.triangles[40][1], m.triangles[40][2]);
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.inconsistent_orientation_edges == 3);
  CHECK(r.closed());
  CHECK(r.manifold());
  CHECK(r.genus == -1);
  CHECK_FALSE(r.watertight());
  CHECK(r.self_intersecting_pairs == 0);  // the soup path (no Surface_mesh can hold it)
  CHECK(mentions(r, "3 edges with inconsistent orientation"));
}

TEST_CASE("all faces flipped: inward, negative volume", "[validate]") {
  SurfaceMesh m = cube({0, 0, 0}, 3.0);
  for (Tri& t : m.triangles) std::swap(t[1], t[2]);
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.watertight());
  CHECK(r.inconsistent_orientation_edges == 0);
  CHECK_FALSE(r.outward);
  CHECK(r.volume_mm3 == Approx(-27.0));
  CHECK_FALSE(r.valid_organ_surface());
  CHECK(mentions(r, "oriented inward"));
}

TEST_CASE("a non-manifold edge: three faces on one edge", "[validate]") {
  SurfaceMesh m = cube();
  m.vertices_lps_mm.push_back({0.5, -1.0, -1.0});  // a fin on the cube edge 0-1 (y = z = 0)
  m.triangles.push_back({0, 1, 8});
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.non_manifold_edges == 1);
  CHECK(r.non_manifold_vertices == 0);
  CHECK(r.boundary_edges == 2);
  CHECK(r.boundary_loops == 1);
  CHECK_FALSE(r.manifold());
  CHECK(r.components == 1);
  CHECK(r.self_intersecting_pairs == 0);  // the fin only shares the edge, at an angle
  CHECK(mentions(r, "1 non-manifold edge"));
}

TEST_CASE("a non-manifold vertex: two cubes sharing one corner", "[validate]") {
  SurfaceMesh a = cube(), b = cube({1, 1, 1}, 1.0);
  SurfaceMesh m = merged(a, b);
  // b's vertex 0 is (1,1,1) = a's vertex 7: weld it.
  for (Tri& t : m.triangles)
    for (auto& v : t)
      if (v == 8) v = 7;
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.non_manifold_vertices == 1);
  CHECK(r.non_manifold_edges == 0);
  CHECK(r.unreferenced_vertices == 1);  // the welded-away copy
  CHECK(r.components == 2);
  CHECK(r.component_reports[0].genus == 0);  // each cube alone is fine
  CHECK(r.genus == -1);
  CHECK_FALSE(r.manifold());
  CHECK(r.self_intersecting_pairs == 0);  // touching at the shared vertex only
  CHECK(mentions(r, "1 non-manifold vertex"));
}

TEST_CASE("degenerate faces: a repeated index and a collinear T-junction face", "[validate]") {
  SECTION("repeated index") {
    SurfaceMesh m = icosphere(1);
    m.triangles.push_back({3, 3, 5});
    const SurfaceValidationReport r = validate_surface(m);
    CHECK(r.degenerate_faces == 1);
    CHECK(r.first_degenerate_face == 80);
    CHECK(r.closed());  // the bad face takes no part in the topology
    CHECK_FALSE(r.watertight());
    CHECK(mentions(r, "1 degenerate face"));
  }
  SECTION("collinear face closing a T-junction (cube side 2, m = midpoint of a top edge)") {
    SurfaceMesh m = cube({0, 0, 0}, 2.0);
    const std::int32_t a = 4, b = 5, c = 7, d = 6;  // top face z = 2: (0,0,2) (2,0,2) (2,2,2) (0,2,2)
    std::erase_if(m.triangles, [](const Tri& t) { return t[0] >= 4 && t[1] >= 4 && t[2] >= 4; });
    m.vertices_lps_mm.push_back({1, 0, 2});
    const std::int32_t mid = 8;
    m.triangles.insert(m.triangles.end(), {{a, mid, d}, {mid, c, d}, {mid, b, c}, {a, b, mid}});
    const SurfaceValidationReport r = validate_surface(m);
    CHECK(r.degenerate_faces == 1);
    CHECK(r.first_degenerate_face == 13);
    CHECK(r.closed());
    CHECK(r.manifold());
    CHECK(r.inconsistent_orientation_edges == 0);
    CHECK(r.volume_mm3 == Approx(8.0));
    CHECK(mentions(r, "1 degenerate face"));
    // CGAL reports the collinear face as (f, f), and the top triangles touching edge a-b at m as intersecting.
    const auto expected = oracle_pairs(m);
    CHECK(our_pairs(m, SelfIntersectionMethod::Automatic) == expected);
    CHECK(our_pairs(m, SelfIntersectionMethod::TriangleSoup) == expected);
    CHECK(std::count_if(expected.begin(), expected.end(), [](auto p) { return p.first == p.second; }) == 1);
    CHECK(r.self_intersecting_pairs == static_cast<std::int64_t>(expected.size()) - 1);
  }
}

TEST_CASE("a duplicate face", "[validate]") {
  SurfaceMesh m = icosphere(1);
  m.triangles.push_back(m.triangles[11]);
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.duplicate_faces == 1);
  CHECK(r.non_manifold_edges == 3);
  CHECK(r.self_intersecting_pairs >= 1);  // the twins overlap
  CHECK(std::find(r.listed_pairs.begin(), r.listed_pairs.end(), std::pair<std::int32_t, std::int32_t>{11, 80}) !=
        r.listed_pairs.end());
  CHECK(mentions(r, "1 duplicate face"));
}

TEST_CASE("two crossing spheres in one mesh: self-intersections agree with CGAL", "[validate]") {
  const SurfaceMesh m = merged(icosphere(2, 1.0), icosphere(2, 1.0, {1.0, 0.1, 0.05}));
  const auto expected = oracle_pairs(m);
  REQUIRE(expected.size() > 10);
  CHECK(our_pairs(m, SelfIntersectionMethod::Automatic) == expected);
  CHECK(our_pairs(m, SelfIntersectionMethod::TriangleSoup) == expected);
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.self_intersecting_pairs == static_cast<std::int64_t>(expected.size()));
  CHECK(r.components == 2);
  CHECK_FALSE(r.watertight());
  CHECK(mentions(r, "self-intersecting face pairs"));
  // Each listed pair has one face from each sphere (a sphere alone is clean).
  for (const auto& [i, j] : r.listed_pairs) CHECK((i < 320) != (j < 320));
  // Separated spheres: no pair.
  CHECK(validate_surface(merged(icosphere(2, 1.0), icosphere(2, 1.0, {2.5, 0, 0}))).self_intersecting_pairs == 0);
}

TEST_CASE("two triangles sharing an edge: a coplanar fold-over intersects, a flat hinge does not", "[validate]") {
  for (const double y3 : {0.5, -1.0}) {  // opposite vertex on the same side of edge 0-1 as vertex 2, or across
    const SurfaceMesh m{"", {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.5, y3, 0}}, {{0, 1, 2}, {1, 0, 3}}};
    const std::vector<std::pair<std::int32_t, std::int32_t>> expected =
        y3 > 0 ? std::vector<std::pair<std::int32_t, std::int32_t>>{{0, 1}}
               : std::vector<std::pair<std::int32_t, std::int32_t>>{};
    CAPTURE(y3);
    CHECK(oracle_pairs(m) == expected);
    CHECK(our_pairs(m, SelfIntersectionMethod::Automatic) == expected);
    CHECK(our_pairs(m, SelfIntersectionMethod::TriangleSoup) == expected);
    // Non-manifold variant (a third face on the same edge) goes through the soup: same verdict for the pair.
    SurfaceMesh fin = m;
    fin.vertices_lps_mm.push_back({0.5, 0, 1});
    fin.triangles.push_back({0, 1, 4});
    const auto pairs = our_pairs(fin, SelfIntersectionMethod::Automatic);
    CHECK(pairs == expected);
    CHECK(validate_surface(fin).non_manifold_edges == 1);
  }
}

TEST_CASE("an unreferenced vertex", "[validate]") {
  SurfaceMesh m = icosphere(1);
  m.vertices_lps_mm.push_back({5, 5, 5});
  const SurfaceValidationReport r = validate_surface(m);
  CHECK(r.unreferenced_vertices == 1);
  CHECK(r.watertight());
  CHECK_FALSE(r.valid_organ_surface());
  CHECK(mentions(r, "1 unreferenced vertex"));
}

TEST_CASE("garbage never throws: empty mesh, bad indices, NaN vertices", "[validate]") {
  CHECK_FALSE(validate_surface(SurfaceMesh{}).valid_organ_surface());
  CHECK(mentions(validate_surface(SurfaceMesh{}), "no triangles"));
  SurfaceMesh m = icosphere(1);
  m.triangles.push_back({0, 1, 9999});
  m.triangles.push_back({0, -1, 2});
  m.vertices_lps_mm[5] = {std::numeric_limits<double>::quiet_NaN(), 0, 0};
  SurfaceValidationReport r;
  REQUIRE_NOTHROW(r = validate_surface(m));
  CHECK(r.non_finite_vertices == 1);
  CHECK(r.invalid_faces == 2 + 5);  // the two bad faces and the 5 faces around the NaN vertex (valence 5)
  CHECK(r.boundary_edges == 5);     // the NaN vertex's fan is left out: a pentagonal hole
  CHECK(r.boundary_loops == 1);
  CHECK(mentions(r, "7 faces have an out-of-range index or a non-finite vertex"));
  CHECK(std::isfinite(r.volume_mm3));
  CHECK(std::isfinite(r.area_mm2));
}

TEST_CASE("fixture family: random soups on an integer grid and jittered spheres", "[validate]") {
  std::mt19937 rng(12345);
  int compared = 0, with_pairs = 0;
  for (int iter = 0; iter < 300; ++iter) {
    SurfaceMesh m;
    const bool sphere = iter % 3 == 0;
    if (sphere) {
      // Jittered icosphere: manifold and oriented, but folds and crossings appear.
      m = icosphere(1);
      std::uniform_real_distribution<double> jitter(-0.35, 0.35);
      for (Vec3& v : m.vertices_lps_mm) v = v + Vec3{jitter(rng), jitter(rng), jitter(rng)};
    } else {
      // Small integer coordinates: exact coplanar, collinear and touching configurations are frequent.
      std::uniform_int_distribution<int> coord(0, 2), nv(4, 9), nf(1, 12);
      const int n = nv(rng);
      for (int i = 0; i < n; ++i)
        m.vertices_lps_mm.push_back({double(coord(rng)), double(coord(rng)), double(coord(rng))});
      std::uniform_int_distribution<int> index(iter % 7 == 1 ? -1 : 0, iter % 7 == 1 ? n : n - 1);
      const int f = nf(rng);
      for (int i = 0; i < f; ++i) m.triangles.push_back({index(rng), index(rng), index(rng)});
    }
    SurfaceValidationReport r;
    REQUIRE_NOTHROW(r = validate_surface(m));
    CAPTURE(iter);
    CHECK(r.problems().empty() == r.valid_organ_surface());
    const SurfaceTopology topo = analyze_topology(m);
    std::int64_t incidences = 0;
    for (const TopoEdge& e : topo.edges) incidences += e.faces;
    CHECK(incidences == 3 * topo.usable_faces);
    std::int64_t component_faces = 0;
    for (const auto& c : r.component_reports) component_faces += c.faces;
    CHECK(component_faces == topo.usable_faces);
    // Wherever CGAL's Surface_mesh can hold the mesh, the soup path must give CGAL's pairs exactly.
    const bool representable = topo.usable_faces == r.triangles && r.manifold() && r.duplicate_faces == 0 &&
                               r.inconsistent_orientation_edges == 0;
    if (!representable) continue;
    std::vector<std::pair<std::int32_t, std::int32_t>> expected;
    try {
      expected = oracle_pairs(m);
    } catch (const std::invalid_argument&) {
      continue;
    }
    ++compared;
    if (!expected.empty()) ++with_pairs;
    CHECK(our_pairs(m, SelfIntersectionMethod::TriangleSoup) == expected);
    CHECK(our_pairs(m, SelfIntersectionMethod::Automatic) == expected);
  }
  CHECK(compared >= 100);
  CHECK(with_pairs >= 20);
}

TEST_CASE("problems() is empty exactly when valid_organ_surface(); to_json carries the report", "[validate]") {
  std::vector<SurfaceMesh> family = {icosphere(2), cube(), torus(16, 8, 5, 2), merged(cube(), cube({3, 0, 0}))};
  SurfaceMesh holed = icosphere(1);
  holed.triangles.pop_back();
  family.push_back(holed);
  for (const SurfaceMesh& m : family) {
    const SurfaceValidationReport r = validate_surface(m);
    CHECK(r.problems().empty() == r.valid_organ_surface());
    const nlohmann::json j = to_json(r);
    CHECK(j.at("boundary_edges") == r.boundary_edges);
    CHECK(j.at("genus") == r.genus);
    CHECK(j.at("valid_organ_surface") == r.valid_organ_surface());
    CHECK(j.at("problems").get<std::vector<std::string>>() == r.problems());
    CHECK(j.at("component_reports").size() == r.component_reports.size());
  }
  SurfaceValidationOptions no_si;
  no_si.check_self_intersections = false;
  const SurfaceValidationReport r = validate_surface(icosphere(1), no_si);
  CHECK_FALSE(r.watertight());
  CHECK(mentions(r, "not checked"));
}

TEST_CASE("require_valid_surface throws TopologyError naming the caller and the problem", "[validate]") {
  REQUIRE_NOTHROW(require_valid_surface(icosphere(2), "stitch output"));
  SurfaceMesh m = icosphere(2);
  m.organ = "liver";
  m.triangles.pop_back();
  try {
    require_valid_surface(m, "stitch output");
    FAIL("no exception");
  } catch (const TopologyError& e) {
    const std::string msg = e.what();
    CHECK(msg.find("stitch output") != std::string::npos);
    CHECK(msg.find("liver") != std::string::npos);
    CHECK(msg.find("3 boundary edges in 1 hole") != std::string::npos);
    CHECK(e.code() == ExitCode::TopologyError);
  }
}

TEST_CASE("surface distance: exact planar cases", "[validate]") {
  const SurfaceMesh from{"", {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}}};
  SECTION("parallel plane at h: every sample at h") {
    const SurfaceMesh to{"", {{-10, -10, 0.7}, {30, -10, 0.7}, {-10, 30, 0.7}}, {{0, 1, 2}}};
    const SurfaceDistance d = surface_distance(from, {to}, 0.1);
    CHECK(d.max_mm == Approx(0.7));
    CHECK(d.mean_mm == Approx(0.7));
    CHECK(d.rms_mm == Approx(0.7));
  }
  SECTION("perpendicular plane x = -1: distance x + 1, mean 4/3, rms sqrt(11/6), max 2 at (1,0,0)") {
    const SurfaceMesh to{"", {{-1, -10, -10}, {-1, 30, -10}, {-1, -10, 30}}, {{0, 1, 2}}};
    const SurfaceDistance d = surface_distance(from, {to}, 0.01);
    CHECK(d.max_mm == Approx(2.0));
    CHECK(d.worst_lps_mm[0] == Approx(1.0));
    CHECK(d.closest_lps_mm[0] == Approx(-1.0));
    CHECK(d.mean_mm == Approx(4.0 / 3.0).epsilon(1e-9));  // the midpoint rule is exact for a linear function
    CHECK(d.rms_mm == Approx(std::sqrt(11.0 / 6.0)).epsilon(1e-4));
  }
  CHECK(surface_distance(from, {from}, 0.05).max_mm < 1e-12);
  CHECK_THROWS_AS(surface_distance(from, {from}, 0.0), InvalidInput);
  CHECK_THROWS_AS(surface_distance(from, {}, 0.1), InvalidInput);
}

TEST_CASE("surface distance: icosphere vs a scaled copy within the chord error", "[validate]") {
  const double r = 10.0, s = 1.2, R = s * r;
  const SurfaceMesh inner = icosphere(3, r), outer = icosphere(3, R);
  // Both polyhedra lie between their inscribed ball (radius r_in, s * r_in) and the sphere, so every distance lies in
  // [s r_in - r, R - r_in]: the radius difference 2 mm minus s * chord error, plus the chord error.
  const double r_in = inscribed_radius(inner), chord = r - r_in;
  const double lo = s * r_in - r, hi = R - r_in;
  CHECK(chord < 0.1);  // level 3: 0.07 mm at r = 10
  const SurfaceDistance io = surface_distance(inner, {outer}, 0.5), oi = surface_distance(outer, {inner}, 0.5);
  for (const SurfaceDistance& d : {io, oi}) {
    CHECK(d.max_mm <= hi);
    CHECK(d.max_mm >= lo);
    CHECK(d.mean_mm >= lo);
    CHECK(d.mean_mm <= d.rms_mm);
    CHECK(d.rms_mm <= d.max_mm);
  }
  const double h = hausdorff_mm(inner, {outer}, 0.5);
  CHECK(h == std::max(io.max_mm, oi.max_mm));
  CHECK(hausdorff_mm(outer, {inner}, 0.5) == Approx(h));
  // Against the union of two halves of the outer sphere the distance is the same as against the whole.
  SurfaceMesh north = outer, south = outer;
  std::erase_if(north.triangles, [&](const Tri& t) { return outer.vertices_lps_mm[t[0]][2] < 0; });
  std::erase_if(south.triangles, [&](const Tri& t) { return outer.vertices_lps_mm[t[0]][2] >= 0; });
  CHECK(surface_distance(inner, {north, south}, 0.5).max_mm == Approx(io.max_mm));
}

namespace {

//! Closest-point distance from p to triangle abc (Ericson, Real-Time Collision Detection 5.1.5), by hand.
double point_triangle_mm(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return norm(p - a);
  const Vec3 bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return norm(p - b);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return norm(p - (a + (d1 / (d1 - d3)) * ab));
  const Vec3 cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return norm(p - c);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return norm(p - (a + (d2 / (d2 - d6)) * ac));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return norm(p - (b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b)));
  const double den = 1.0 / (va + vb + vc);
  return norm(p - (a + (vb * den) * ab + (vc * den) * ac));
}

}  // namespace

TEST_CASE("surface distance: the pruned max and the mean equal brute force over every sample", "[validate]") {
  // Noisy spheres against a noisy, shifted, flattened one: the max lies on a face interior or edge, not a corner.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> noise(-0.4, 0.4);
  for (int trial = 0; trial < 3; ++trial) {
    SurfaceMesh from = icosphere(2, 10.0), to = icosphere(3, 9.0, {1.5, -0.5 * trial, 0.8});
    for (Vec3& v : from.vertices_lps_mm) v = v + Vec3{noise(rng), noise(rng), noise(rng)};
    for (Vec3& v : to.vertices_lps_mm) v = Vec3{v[0], v[1], 0.6 * v[2]} + Vec3{noise(rng), noise(rng), noise(rng)};
    const double spacing = 0.9;
    // The documented sample set, each distance by brute force over every target triangle.
    auto dist = [&](const Vec3& p) {
      double d = std::numeric_limits<double>::infinity();
      for (const auto& t : to.triangles)
        d = std::min(d, point_triangle_mm(p, to.vertices_lps_mm[t[0]], to.vertices_lps_mm[t[1]], to.vertices_lps_mm[t[2]]));
      return d;
    };
    double max = 0, sum = 0, sq = 0, weight = 0;
    std::int64_t samples = static_cast<std::int64_t>(from.vertices_lps_mm.size());
    for (const Vec3& v : from.vertices_lps_mm) max = std::max(max, dist(v));
    for (const auto& t : from.triangles) {
      const auto& V = from.vertices_lps_mm;
      const Vec3 a = V[t[0]], e1 = V[t[1]] - a, e2 = V[t[2]] - a;
      const int n = std::max(1, int(std::ceil(std::max({norm(e1), norm(e2), norm(V[t[2]] - V[t[1]])}) / spacing)));
      auto at = [&](double x, double y) { return a + (x / n) * e1 + (y / n) * e2; };
      for (int x = 0; x <= n; ++x)
        for (int y = 0; x + y <= n; ++y) max = std::max(max, dist(at(x, y))), samples += !(x == 0 && y == 0) && x != n && y != n;
      const double w = 0.5 * norm(cross(e1, e2)) / (n * n);
      for (int x = 0; x < n; ++x)
        for (int y = 0; x + y < n; ++y)
          for (int upper = 0; upper < (x + y + 1 < n ? 2 : 1); ++upper) {  // the sub-triangles' centroids
            const double d = dist(upper ? at(x + 2.0 / 3, y + 2.0 / 3) : at(x + 1.0 / 3, y + 1.0 / 3));
            max = std::max(max, d);
            sum += w * d, sq += w * d * d, weight += w, ++samples;
          }
    }
    const SurfaceDistance full = surface_distance(from, {to}, spacing), only = surface_distance_max(from, {to}, spacing);
    INFO("trial " << trial);
    CHECK(full.max_mm == Approx(max).epsilon(1e-12));
    CHECK(only.max_mm == full.max_mm);
    CHECK(only.worst_lps_mm == full.worst_lps_mm);
    CHECK(full.mean_mm == Approx(sum / weight).epsilon(1e-12));
    CHECK(full.rms_mm == Approx(std::sqrt(sq / weight)).epsilon(1e-12));
    CHECK(only.mean_mm == 0.0);
    CHECK(dist(full.worst_lps_mm) == Approx(full.max_mm).epsilon(1e-12));
    // The bound prunes: fewer points than the documented sample set are queried.
    CHECK(full.samples < samples);
    CHECK(only.samples < full.samples);
  }
}

TEST_CASE("dihedral angles: cube and icosahedron", "[validate]") {
  const SurfaceMesh c = cube();
  const std::vector<double> angles = dihedral_angles_deg(c);
  REQUIRE(angles.size() == 18);
  CHECK(std::count_if(angles.begin(), angles.end(), [](double a) { return std::abs(a - 90) < 1e-9; }) == 12);
  CHECK(std::count_if(angles.begin(), angles.end(), [](double a) { return std::abs(a) < 1e-9; }) == 6);
  // Top face z = 1 (vertices 4..7): its 4 cube edges (90) and its diagonal (0).
  const DihedralComparison cmp = compare_dihedral_angles(c, {false, false, false, false, true, true, true, true});
  CHECK(cmp.subset.count == 5);
  CHECK(cmp.subset.mean == Approx(72.0));
  CHECK(cmp.rest.count == 13);
  CHECK(cmp.rest.mean == Approx(8 * 90.0 / 13));
  CHECK(cmp.rest.max == Approx(90.0));
  CHECK(cmp.rest.min == Approx(0.0).margin(1e-12));
  // Icosahedron: 180 - 138.19 deg = acos(sqrt(5) / 3) on all 30 edges.
  const ValueSummary ico = summarize_values(dihedral_angles_deg(icosphere(0)));
  CHECK(ico.count == 30);
  CHECK(ico.min == Approx(std::acos(std::sqrt(5.0) / 3) * 180 / std::numbers::pi));
  CHECK(ico.max == Approx(ico.min));
  // Percentiles of 0..100.
  std::vector<double> v;
  for (int i = 0; i <= 100; ++i) v.push_back(100 - i);
  const ValueSummary s = summarize_values(v);
  CHECK(s.p50 == Approx(50));
  CHECK(s.p90 == Approx(90));
  CHECK(s.p99 == Approx(99));
  // Flipped or boundary edges have no dihedral angle.
  SurfaceMesh holed = cube();
  holed.triangles.pop_back();
  CHECK(dihedral_angles_deg(holed).size() == 15);
}

TEST_CASE("validate_surface timing on ~82k and ~328k triangle spheres", "[.validate_perf]") {
  // Wall and process CPU time (all threads) per call; no assertion on them.
  struct Stamp {
    std::chrono::steady_clock::time_point wall = std::chrono::steady_clock::now();
    std::clock_t cpu = std::clock();
  };
  auto since = [](const Stamp& a) {
    const Stamp b;
    std::ostringstream s;
    s << std::chrono::duration<double, std::milli>(b.wall - a.wall).count() << " ms wall / "
      << 1000.0 * double(b.cpu - a.cpu) / CLOCKS_PER_SEC << " ms cpu";
    return s.str();
  };
  for (int level : {6, 7}) {
    const SurfaceMesh m = icosphere(level, 100.0), m2 = icosphere(level, 101.0);
    Stamp t;
    const SurfaceValidationReport r = validate_surface(m);
    std::cout << "level " << level << ", " << r.triangles << " triangles: validate (Surface_mesh PMP) " << since(t);
    SurfaceValidationOptions soup;
    soup.self_intersection_method = SelfIntersectionMethod::TriangleSoup;
    t = Stamp{};
    const SurfaceValidationReport rs = validate_surface(m, soup);
    std::cout << "; validate (soup) " << since(t);
    SurfaceValidationOptions no_si;
    no_si.check_self_intersections = false;
    t = Stamp{};
    validate_surface(m, no_si);
    std::cout << "; validate (no self-intersection search) " << since(t);
    t = Stamp{};
    const SurfaceDistance d = surface_distance(m, {m2}, r.mean_edge_mm);
    std::cout << "; surface_distance " << since(t) << " for " << d.samples << " samples (max " << d.max_mm << " mm)\n";
    CHECK(r.valid_organ_surface());
    CHECK(rs.valid_organ_surface());
  }
}
