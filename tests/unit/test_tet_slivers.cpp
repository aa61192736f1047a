// Sliver handling of the tetrahedralize stage (stages/tetrahedralize/capped_slivers.h): the surface edge under a
// capped sliver, surface edge splits that keep the geometry, and interior smoothing that keeps the boundary.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <set>

#include "stages/segment/quad_sphere.h"
#include "stages/segment/rasterize.h"  // enclosed_volume_mm3
#include "stages/tetrahedralize/capped_slivers.h"
#include "stages/tetrahedralize/tet_regions.h"
#include "stages/tetrahedralize/tetgen_mesh.h"
#include "stages/validate/tet_quality.h"

using namespace psm;

namespace {

SurfaceMesh sphere_surface(int side, double radius, const Vec3& centre) {
  const QuadSphere q = make_quad_sphere(side);
  return {"liver", place_sphere(q, centre, radius), q.triangles};
}

double area_mm2(const SurfaceMesh& s) {
  double a = 0;
  for (const auto& t : s.triangles)
    a += 0.5 * norm(cross(s.vertices_lps_mm[t[1]] - s.vertices_lps_mm[t[0]],
                          s.vertices_lps_mm[t[2]] - s.vertices_lps_mm[t[0]]));
  return a;
}

}  // namespace

TEST_CASE("slivers: the shared surface edge of a flat tet with two faces on the surface", "[tetgen][slivers]") {
  // A cap: a-b is the surface edge, c and d the far corners of the two surface triangles (a,b,c) and (b,a,d), nearly
  // coplanar (the tet is 0.05 mm high over 2 mm).
  TetMesh m;
  m.vertices_lps_mm = {{0, 0, 0}, {2, 0, 0}, {1, 1, 0.05}, {1, -1, 0.05}};
  m.tets = {{0, 1, 2, 3}};
  if (dot(cross(m.vertices_lps_mm[1] - m.vertices_lps_mm[0], m.vertices_lps_mm[2] - m.vertices_lps_mm[0]),
          m.vertices_lps_mm[3] - m.vertices_lps_mm[0]) < 0)
    m.tets = {{0, 1, 3, 2}};
  m.region = {0};
  m.organs = {"liver"};
  REQUIRE(tet_element_quality(m.vertices_lps_mm[0], m.vertices_lps_mm[1], m.vertices_lps_mm[m.tets[0][2]],
                              m.vertices_lps_mm[m.tets[0][3]])
              .min_dihedral_deg < 10);
  const std::vector<TetBoundaryFace> two{{{0, 1, 2}, 0, -1}, {{1, 0, 3}, 0, -1}};
  const auto edges = capped_sliver_edges(m, two, 10.0);
  REQUIRE(edges.size() == 1);
  CHECK(edges[0][0] == Vec3{0, 0, 0});
  CHECK(edges[0][1] == Vec3{2, 0, 0});
  CHECK(capped_sliver_edges(m, two, 1.0).empty());  // above a 1 deg target it is not a sliver
  // One face on the surface, and a-b not among the surface edges: the surface edges of the tet are returned instead.
  const std::vector<TetBoundaryFace> one{{{0, 2, 3}, 0, -1}};
  const auto e1 = capped_sliver_edges(m, one, 10.0);
  CHECK(e1.size() == 3);
  for (const auto& e : e1) CHECK_FALSE((e[0] == Vec3{0, 0, 0} && e[1] == Vec3{2, 0, 0}));
}

TEST_CASE("slivers: splitting surface edges keeps a closed surface with the same area and volume",
          "[tetgen][slivers]") {
  const SurfaceMesh s = sphere_surface(6, 25.0, {10, -20, 130});
  SurfaceMesh split = s;
  std::vector<int> tags(s.triangles.size(), 7);
  std::vector<std::array<Vec3, 2>> edges;
  for (std::size_t t = 0; t < s.triangles.size(); t += 37) {
    std::array<Vec3, 2> e{s.vertices_lps_mm[s.triangles[t][0]], s.vertices_lps_mm[s.triangles[t][1]]};
    edges.push_back(e);
  }
  edges.push_back({Vec3{1e6, 0, 0}, Vec3{0, 1e6, 0}});  // not an edge: skipped
  const std::size_t n = split_surface_edges(split.vertices_lps_mm, split.triangles, tags, edges);
  CHECK(n >= edges.size() / 2);
  CHECK(n < edges.size());
  CHECK(split.triangles.size() == s.triangles.size() + 2 * n);
  CHECK(split.vertices_lps_mm.size() == s.vertices_lps_mm.size() + n);
  CHECK(tags.size() == split.triangles.size());
  CHECK(std::all_of(tags.begin(), tags.end(), [](int t) { return t == 7; }));
  CHECK_NOTHROW(check_closed_surface(split, "test"));  // closed 2-manifold, no degenerate triangles
  CHECK(enclosed_volume_mm3(split) == Approx(enclosed_volume_mm3(s)).epsilon(1e-12));
  CHECK(area_mm2(split) == Approx(area_mm2(s)).epsilon(1e-12));
}

TEST_CASE("slivers: smoothing moves interior vertices only, never lowers the worst angle or inverts",
          "[tetgen][slivers]") {
  const SurfaceMesh s = sphere_surface(8, 30.0, {0, 0, 0});
  TetrahedralizeOptions o;
  o.capped_sliver_rounds = 0;
  o.smooth_slivers = false;
  const TetrahedralizeResult r = tetrahedralize({s}, o);
  TetMesh m = r.parts.at(0).mesh;
  const auto& boundary = r.parts[0].boundary_faces;
  std::set<std::int32_t> on_boundary;
  for (const auto& f : boundary) on_boundary.insert(f.vertices.begin(), f.vertices.end());
  // Spoil the interior: jitter every interior vertex, undoing moves that invert a tet.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.2, 1.2);
  std::vector<std::vector<std::size_t>> star(m.vertices_lps_mm.size());
  for (std::size_t t = 0; t < m.tets.size(); ++t)
    for (auto v : m.tets[t]) star[static_cast<std::size_t>(v)].push_back(t);
  for (std::size_t v = 0; v < m.vertices_lps_mm.size(); ++v) {
    if (on_boundary.count(static_cast<std::int32_t>(v))) continue;
    const Vec3 keep = m.vertices_lps_mm[v];
    m.vertices_lps_mm[v] = keep + Vec3{u(rng), u(rng), u(rng)};
    for (std::size_t t : star[v]) {
      const auto& T = m.tets[t];
      const auto& X = m.vertices_lps_mm;
      if (dot(cross(X[T[1]] - X[T[0]], X[T[2]] - X[T[0]]), X[T[3]] - X[T[0]]) <= 0) {
        m.vertices_lps_mm[v] = keep;
        break;
      }
    }
  }
  const TetMesh spoiled = m;
  const TetQualityReport before = tet_quality_report(spoiled);
  REQUIRE(before.min_dihedral_deg.min < 10);
  REQUIRE(before.inverted_count == 0);
  std::size_t bad_before = 0, bad_after = 0;
  for (const auto& e : tet_mesh_quality(spoiled)) bad_before += e.min_dihedral_deg < 10;
  const SliverSmoothingResult sm = smooth_sliver_vertices(m, boundary, 10.0, 1.5);
  const TetQualityReport after = tet_quality_report(m);
  for (const auto& e : tet_mesh_quality(m)) bad_after += e.min_dihedral_deg < 10;
  CHECK(sm.vertices_moved > 0);
  CHECK(sm.min_dihedral_before_deg == Approx(before.min_dihedral_deg.min));
  CHECK(sm.min_dihedral_after_deg == Approx(after.min_dihedral_deg.min));
  CHECK(after.min_dihedral_deg.min >= before.min_dihedral_deg.min);
  CHECK(bad_after < bad_before / 2);
  CHECK(after.inverted_count == 0);
  CHECK(after.zero_volume_count == 0);
  CHECK(after.radius_edge_ratio.max <= std::max(1.5, before.radius_edge_ratio.max));
  CHECK(after.total_volume_mm3 == Approx(before.total_volume_mm3).epsilon(1e-10));
  std::size_t moved = 0;
  for (std::size_t v = 0; v < m.vertices_lps_mm.size(); ++v) {
    if (on_boundary.count(static_cast<std::int32_t>(v))) CHECK(m.vertices_lps_mm[v] == spoiled.vertices_lps_mm[v]);
    moved += m.vertices_lps_mm[v] != spoiled.vertices_lps_mm[v];
  }
  CHECK(moved == sm.vertices_moved);
}

TEST_CASE("slivers: the default rounds leave fewer tets under the target than TetGen alone", "[tetgen][slivers]") {
  const SurfaceMesh s = sphere_surface(12, 40.0, {0, 0, 0});
  TetrahedralizeOptions plain;
  plain.capped_sliver_rounds = 0;
  plain.smooth_slivers = false;
  const TetrahedralizeResult a = tetrahedralize({s}, plain);
  const TetrahedralizeResult b = tetrahedralize({s}, TetrahedralizeOptions{});
  INFO("TetGen alone: min " << a.parts[0].min_dihedral_deg << " deg, " << a.parts[0].tets_below_min_dihedral
                            << " under 10; with the passes: min " << b.parts[0].min_dihedral_deg << " deg, "
                            << b.parts[0].tets_below_min_dihedral << " (" << b.runs << " runs)");
  CHECK(b.parts[0].min_dihedral_deg >= a.parts[0].min_dihedral_deg);
  CHECK(b.parts[0].tets_below_min_dihedral <= a.parts[0].tets_below_min_dihedral);
  CHECK(b.parts[0].inverted_tets == 0);
  const BoundaryConformity c = check_boundary(b.parts[0].mesh, {s}, 1e-6);
  CHECK(c.conforming);
  CHECK(std::abs(c.regions[0].rel_difference) < 1e-9);
  WARN("TetGen alone: min " << a.parts[0].min_dihedral_deg << " deg, " << a.parts[0].tets_below_min_dihedral
                            << " under 10; with the passes: min " << b.parts[0].min_dihedral_deg << " deg, "
                            << b.parts[0].tets_below_min_dihedral << " (" << b.runs << " runs)");
}
