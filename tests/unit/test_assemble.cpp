// The assemble stage core (stages/assemble): hand-built inputs for static removal and the zipper, and the fixture
// family of 1-8 touching deformed quad-spheres, each checked independently of the stage's own validation: closure,
// manifoldness and Euler characteristic here, self-intersection by the CGAL oracle, volume against the partial meshes
// plus their contact gap, Hausdorff distances by a CGAL AABB tree, dihedral angles of the seam vs the rest.
#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <iostream>
#include <map>
#include <random>

#include "pipeline/errors.h"
#include "stages/assemble/assemble.h"
#include "stages/assemble/contact_bridges.h"
#include "stages/assemble/junctions.h"
#include "stages/assemble/mask_surface.h"
#include "stages/assemble/mesh_checks.h"
#include "stages/assemble/remove_static.h"
#include "stages/assemble/seam_smoothing.h"
#include "stages/assemble/zipper.h"
#include "stages/evaluate/metrics.h"
#include "stages/segment/organ_mask.h"
#include "stages/segment/quad_sphere.h"
#include "stages/validate/surface_distance.h"
#include "support/cgal_oracle.h"
#include "support/contact_fixtures.h"
#include "support/test_support.h"

using namespace psm;

namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using CMesh = CGAL::Surface_mesh<K::Point_3>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, CGAL::AABB_face_graph_triangle_primitive<CMesh>>>;

//! Independent topology: every directed edge once and its reverse once; V - E + F over referenced vertices;
//! edge-connected components.
struct Topology {
  bool closed_oriented = true;
  std::int64_t euler = 0;
  int components = 0;
};
Topology topology(const std::vector<Triangle>& tris, std::size_t nv) {
  Topology t;
  std::map<std::pair<int, int>, int> d;
  for (const Triangle& f : tris)
    for (int k = 0; k < 3; ++k) ++d[{f[k], f[(k + 1) % 3]}];
  std::int64_t edges = 0;
  for (const auto& [e, c] : d) {
    const auto it = d.find({e.second, e.first});
    if (c != 1 || it == d.end() || it->second != 1) t.closed_oriented = false;
    edges += e.first < e.second || it == d.end();  // each undirected edge once (boundary edges have no twin)
  }
  std::vector<int> comp(nv, -1);
  std::vector<std::vector<int>> adj(nv);
  for (const auto& [e, c] : d) adj[static_cast<std::size_t>(e.first)].push_back(e.second);
  std::int64_t used = 0;
  for (std::size_t s = 0; s < nv; ++s) {
    if (adj[s].empty() || comp[s] >= 0) continue;
    std::vector<std::size_t> st{s};
    comp[s] = t.components;
    while (!st.empty()) {
      const std::size_t v = st.back();
      st.pop_back();
      ++used;
      for (int w : adj[v])
        if (comp[static_cast<std::size_t>(w)] < 0)
          comp[static_cast<std::size_t>(w)] = t.components, st.push_back(static_cast<std::size_t>(w));
    }
    ++t.components;
  }
  t.euler = used - edges + static_cast<std::int64_t>(tris.size());
  return t;
}

bool vertex_fans_ok(const std::vector<Triangle>& tris, std::size_t nv) {
  // Closed manifold vertex: its link (opposite edges) forms one cycle.
  std::vector<std::map<int, int>> link(nv);
  for (const Triangle& f : tris)
    for (int k = 0; k < 3; ++k) {
      auto& l = link[static_cast<std::size_t>(f[k])];
      if (!l.emplace(f[(k + 1) % 3], f[(k + 2) % 3]).second) return false;
    }
  for (const auto& l : link) {
    if (l.empty()) continue;
    int v = l.begin()->first;
    std::size_t steps = 0;
    do {
      const auto it = l.find(v);
      if (it == l.end()) return false;
      v = it->second;
      ++steps;
    } while (v != l.begin()->first && steps <= l.size());
    if (steps != l.size()) return false;
  }
  return true;
}

CMesh cgal_mesh(const std::vector<std::pair<const std::vector<Vec3>*, const std::vector<Triangle>*>>& parts) {
  CMesh m;
  for (const auto& [pos, tris] : parts) {
    const std::uint32_t off = static_cast<std::uint32_t>(m.number_of_vertices());
    for (const Vec3& p : *pos) m.add_vertex(K::Point_3(p[0], p[1], p[2]));
    for (const Triangle& t : *tris)
      m.add_face(CMesh::Vertex_index(off + static_cast<std::uint32_t>(t[0])),
                 CMesh::Vertex_index(off + static_cast<std::uint32_t>(t[1])),
                 CMesh::Vertex_index(off + static_cast<std::uint32_t>(t[2])));
  }
  return m;
}

//! Max distance from the vertices and triangle centroids of (pos, tris) to the surface in `tree`.
double one_sided_mm(const std::vector<Vec3>& pos, const std::vector<Triangle>& tris, const Tree& tree) {
  double d = 0;
  auto q = [&](const Vec3& p) { d = std::max(d, std::sqrt(tree.squared_distance(K::Point_3(p[0], p[1], p[2])))); };
  for (const Triangle& t : tris) {
    q(pos[static_cast<std::size_t>(t[0])]);
    q((1.0 / 3) * (pos[static_cast<std::size_t>(t[0])] + pos[static_cast<std::size_t>(t[1])] +
                   pos[static_cast<std::size_t>(t[2])]));
  }
  return d;
}

//! The contact gap's volume: over the static vertices of every mesh, (1/3 of the incident triangle area) x (distance
//! to the nearest other mesh), halved because both sides of a contact count the same gap.
double gap_band_mm3(const std::vector<PartialMesh>& meshes) {
  double v = 0;
  for (std::size_t i = 0; i < meshes.size(); ++i) {
    std::vector<std::pair<const std::vector<Vec3>*, const std::vector<Triangle>*>> others;
    for (std::size_t j = 0; j < meshes.size(); ++j)
      if (j != i) others.push_back({&meshes[j].vertices_lps_mm, &meshes[j].triangles});
    if (others.empty()) continue;
    const CMesh o = cgal_mesh(others);
    Tree tree(faces(o).first, faces(o).second, o);
    tree.accelerate_distance_queries();
    const PartialMesh& m = meshes[i];
    std::vector<double> area(m.vertices_lps_mm.size(), 0);
    for (const Triangle& t : m.triangles) {
      const double a =
          0.5 *
          norm(cross(
              m.vertices_lps_mm[static_cast<std::size_t>(t[1])] - m.vertices_lps_mm[static_cast<std::size_t>(t[0])],
              m.vertices_lps_mm[static_cast<std::size_t>(t[2])] - m.vertices_lps_mm[static_cast<std::size_t>(t[0])]));
      for (std::int32_t w : t) area[static_cast<std::size_t>(w)] += a / 3;
    }
    for (std::size_t w = 0; w < m.vertices_lps_mm.size(); ++w)
      if (m.is_static[w]) {
        const Vec3& p = m.vertices_lps_mm[w];
        v += 0.5 * area[w] * std::sqrt(tree.squared_distance(K::Point_3(p[0], p[1], p[2])));
      }
  }
  return v;
}

//! A triangle set in the z = 0 plane: its total area, whether every triangle faces +z (counter-clockwise seen from
//! above), and how often each directed edge occurs.
struct FlatPatch {
  double area = 0;
  bool all_up = true;
  std::map<std::pair<std::int32_t, std::int32_t>, int> edges;
};
FlatPatch flat_patch(const std::vector<Vec3>& p, const std::vector<Triangle>& tris) {
  FlatPatch f;
  for (const Triangle& t : tris) {
    const Vec3 n = cross(p[static_cast<std::size_t>(t[1])] - p[static_cast<std::size_t>(t[0])],
                         p[static_cast<std::size_t>(t[2])] - p[static_cast<std::size_t>(t[0])]);
    f.all_up = f.all_up && n[2] > 0;
    f.area += 0.5 * norm(n);
    for (int k = 0; k < 3; ++k) ++f.edges[{t[k], t[(k + 1) % 3]}];
  }
  return f;
}

}  // namespace

TEST_CASE("assemble: removing the static apex of an octahedron leaves the equator as one loop", "[assemble]") {
  // Equator e0..e3 = +x, +y, -x, -y; top t (static), bottom b. Top faces (e_i, e_i+1, t), bottom (e_i+1, e_i, b):
  // the kept bottom faces hold e_i+1 -> e_i, so the loop runs e0 -> e3 -> e2 -> e1.
  PartialMesh m;
  m.vertices_lps_mm = {{1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  for (int i = 0; i < 4; ++i) {
    m.triangles.push_back({i, (i + 1) % 4, 4});
    m.triangles.push_back({(i + 1) % 4, i, 5});
  }
  m.is_static = {0, 0, 0, 0, 1, 0};
  const StaticRemoval r = remove_static(m);
  CHECK(r.triangles.size() == 4);
  CHECK(r.removed_vertices == 1);
  CHECK(r.cleanup_faces == 0);
  REQUIRE(r.loops.size() == 1);
  std::vector<std::int32_t> loop = r.loops[0];
  std::rotate(loop.begin(), std::find(loop.begin(), loop.end(), 0), loop.end());
  CHECK(loop == std::vector<std::int32_t>{0, 3, 2, 1});
}

TEST_CASE("assemble: static removal on a quad-sphere leaves a disc with one simple loop", "[assemble]") {
  const QuadSphere s = make_quad_sphere(8);
  PartialMesh m{s.unit_positions, s.triangles, std::vector<std::uint8_t>(s.unit_positions.size(), 0)};
  // A cap: every vertex with x > 0.8 is static (plus, as an ear maker, one isolated vertex with x in (0.7, 0.8]).
  std::int64_t marked = 0;
  for (std::size_t v = 0; v < m.is_static.size(); ++v)
    if (s.unit_positions[v][0] > 0.8) m.is_static[v] = 1, ++marked;
  const StaticRemoval r = remove_static(m);
  CHECK(r.static_vertices == marked);
  REQUIRE(r.loops.size() == 1);
  const Topology t = topology(r.triangles, m.vertices_lps_mm.size());
  CHECK(t.euler == 1);  // a disc
  CHECK(t.components == 1);
  // Every loop vertex is non-static and a neighbour of a removed face; consecutive loop vertices share a kept face
  // edge.
  for (std::int32_t v : r.loops[0]) CHECK(m.is_static[static_cast<std::size_t>(v)] == 0);
}

TEST_CASE("assemble: zipping concentric circles of 8 and 13 vertices gives a consistent band of 21 triangles",
          "[assemble]") {
  // Inner circle 0..7 (radius 1) capped by a flat fan to centre 21 (CCW from +z: loop runs CCW); outer circle 8..20
  // (radius 2) capped by a cone to apex 22 below, oriented outward (its loop runs clockwise seen from +z).
  std::vector<Vec3> p;
  for (int i = 0; i < 8; ++i) p.push_back({std::cos(2 * M_PI * i / 8), std::sin(2 * M_PI * i / 8), 0});
  for (int i = 0; i < 13; ++i)
    p.push_back({2 * std::cos(2 * M_PI * i / 13 + 0.1), 2 * std::sin(2 * M_PI * i / 13 + 0.1), 0});
  p.push_back({0, 0, 0});
  p.push_back({0, 0, -1});
  std::vector<Triangle> caps;
  for (int i = 0; i < 8; ++i) caps.push_back({21, i, (i + 1) % 8});
  for (int i = 0; i < 13; ++i) caps.push_back({22, 8 + (i + 1) % 13, 8 + i});
  const auto inner = boundary_loops({caps.begin(), caps.begin() + 8}, p.size());
  const auto outer = boundary_loops({caps.begin() + 8, caps.end()}, p.size());
  REQUIRE(inner.size() == 1);
  REQUIRE(outer.size() == 1);
  const std::vector<Triangle> band = zip_loops(p, inner[0], outer[0]);
  CHECK(band.size() == 21);
  for (const Triangle& t : band) {  // flat annulus seen from +z: every band triangle counter-clockwise
    const Vec3 n = cross(p[static_cast<std::size_t>(t[1])] - p[static_cast<std::size_t>(t[0])],
                         p[static_cast<std::size_t>(t[2])] - p[static_cast<std::size_t>(t[0])]);
    CHECK(n[2] > 0);
  }
  std::vector<Triangle> all = caps;
  all.insert(all.end(), band.begin(), band.end());
  const Topology t = topology(all, p.size());
  CHECK(t.closed_oriented);
  CHECK(t.euler == 2);
  CHECK(t.components == 1);
  CHECK_FALSE(test::cgal_self_intersects(p, all));
  CHECK(test::signed_volume(p, all) > 0);  // outward: the cone below holds the volume
}

TEST_CASE("assemble: zipping two facing open chains fills the strip between them, reversed edges once each",
          "[assemble]") {
  // Mesh A lies below y = 0 (faces CCW from +z), so its boundary runs in -x: a = (2,0) (1,0) (0,0); mesh B lies above
  // y = 1, its boundary runs in +x: b = (0,1) (1,1) (2,1). The band is the 2 x 1 strip, 2 + 2 triangles.
  const std::vector<Vec3> p{{2, 0, 0}, {1, 0, 0}, {0, 0, 0}, {0, 1, 0}, {1, 1, 0}, {2, 1, 0}};
  const std::vector<std::int32_t> a{0, 1, 2}, b{3, 4, 5};
  const std::vector<Triangle> band = zip_chains(p, a, b);
  REQUIRE(band.size() == 4);
  FlatPatch f = flat_patch(p, band);
  auto& edges = f.edges;
  CHECK(f.all_up);  // the orientation of the meshes around it
  CHECK(f.area == Approx(2.0));
  for (const auto& [u, v] : std::vector<std::pair<std::int32_t, std::int32_t>>{{1, 0}, {2, 1}, {4, 3}, {5, 4}})
    CHECK(edges[{u, v}] == 1);  // every chain edge reversed, once
  CHECK(edges[{0, 5}] + edges[{5, 0}] == 1);  // the end diagonals are the band's own boundary
  CHECK(edges[{2, 3}] + edges[{3, 2}] == 1);
  CHECK_THROWS_AS(zip_chains(p, {}, b), InvalidInput);
}

TEST_CASE("assemble: fill_hole triangulates a hole by least area in the surrounding faces' orientation",
          "[assemble]") {
  // A hexagonal hole in an upward-facing surface: its boundary runs clockwise seen from +z.
  std::vector<Vec3> p;
  for (int i = 0; i < 6; ++i) p.push_back({std::cos(-M_PI * i / 3), std::sin(-M_PI * i / 3), 0});
  const std::vector<Triangle> fill = fill_hole(p, {0, 1, 2, 3, 4, 5});
  REQUIRE(fill.size() == 4);
  FlatPatch f = flat_patch(p, fill);
  auto& edges = f.edges;
  CHECK(f.all_up);
  CHECK(f.area == Approx(3 * std::sqrt(3.0) / 2));  // the hexagon's area
  for (int i = 0; i < 6; ++i) CHECK(edges[{(i + 1) % 6, i}] == 1);  // each boundary edge reversed, once
  // A bent quad: diagonal 1-3 gives 0.5 + 0.866, diagonal 0-2 gives 2 x 0.707; the smaller is taken.
  const std::vector<Vec3> q{{0, 0, 0}, {1, 0, 0}, {1, 1, 1}, {0, 1, 0}};
  const std::vector<Triangle> two = fill_hole(q, {3, 2, 1, 0});
  REQUIRE(two.size() == 2);
  for (const Triangle& t : two) CHECK(((t[0] == 1 || t[1] == 1 || t[2] == 1) && (t[0] == 3 || t[1] == 3 || t[2] == 3)));
  CHECK_THROWS_AS(fill_hole(q, {0, 1}), InvalidInput);
}

TEST_CASE("assemble: a loop facing two meshes splits into two arcs; a whole loop does not pair with part of one",
          "[assemble]") {
  // Loop 0 (mesh 0): 12 vertices on a circle of radius 10, 30 degrees apart. Loop 1 (mesh 1): radius 11 beside its
  // vertices 0-5; loop 2 (mesh 2): radius 11 beside 6-11, plus one vertex 0.1 mm outside loop-0 vertex 3 (noise).
  std::vector<Vec3> p;
  auto at = [](double r, int i) { return Vec3{r * std::cos(M_PI * i / 6), r * std::sin(M_PI * i / 6), 0}; };
  std::vector<BoundaryLoop> loops{{0, {}}, {1, {}}, {2, {}}};
  auto add = [&](int loop, Vec3 x) {
    loops[static_cast<std::size_t>(loop)].vertices.push_back(static_cast<std::int32_t>(p.size()));
    p.push_back(x);
  };
  for (int i = 0; i < 12; ++i) add(0, at(10, i));
  for (int i = 5; i >= 0; --i) add(1, at(11, i));
  for (int i = 11; i >= 6; --i) add(2, at(11, i));
  add(2, at(10.1, 3));
  const std::vector<LoopArc> arcs = split_loops_by_facing(p, loops, 3);
  std::vector<LoopArc> of0;
  for (const LoopArc& a : arcs)
    if (a.loop == 0) of0.push_back(a);
  REQUIRE(of0.size() == 2);
  CHECK(of0[0].facing_mesh == 1);
  CHECK(of0[0].vertices == std::vector<std::int32_t>{0, 1, 2, 3, 4, 5});  // vertex 3's single vote is noise
  CHECK(of0[1].facing_mesh == 2);
  CHECK(of0[1].vertices == std::vector<std::int32_t>{6, 7, 8, 9, 10, 11});
  CHECK_FALSE(of0[0].closed);
  // Without the noise filter vertex 3 is an arc of its own.
  std::size_t unfiltered = 0;
  for (const LoopArc& a : split_loops_by_facing(p, loops, 1)) unfiltered += a.loop == 0;
  CHECK(unfiltered == 4);
  // Loop 1 faces only mesh 0: one closed arc, which cannot pair with loop 0's open arc facing it.
  const ArcPairing ap = pair_arcs(p, arcs, {});
  bool reported = false;
  for (const std::string& why : ap.problems)
    reported = reported || why.find("a whole loop against a part") != std::string::npos;
  CHECK(reported);
  CHECK_THROWS_AS(split_loops_by_facing(p, loops, 0), InvalidInput);
}

TEST_CASE("assemble: every contact fixture gives one valid surface close to its partial meshes", "[assemble]") {
  for (const std::string& name : test::contact_fixture_names()) {
    DYNAMIC_SECTION(name) {
      const test::ContactFixture& f = test::contact_fixture(name);
      const std::vector<PartialMesh> parts = partial_meshes_of(f.deformed, 0);
      const AssembleResult r = assemble_organ(parts, name);
      const SurfaceMesh& s = r.surface;
      const Topology t = topology(s.triangles, s.vertices_lps_mm.size());
      const double volume = test::signed_volume(s.vertices_lps_mm, s.triangles);
      double sum = 0;
      for (const PartialMesh& m : parts) sum += test::signed_volume(m.vertices_lps_mm, m.triangles);
      const double gap = gap_band_mm3(parts);
      const double reference = sum + gap;
      CHECK(r.contact_gap.volume_mm3 == Approx(gap).epsilon(1e-9));  // the stage's own measure, for report.json
      std::vector<std::pair<const std::vector<Vec3>*, const std::vector<Triangle>*>> all;
      for (const PartialMesh& m : parts) all.push_back({&m.vertices_lps_mm, &m.triangles});
      const CMesh pm = cgal_mesh(all);
      Tree ptree(faces(pm).first, faces(pm).second, pm);
      ptree.accelerate_distance_queries();
      const CMesh rm = cgal_mesh({{&s.vertices_lps_mm, &s.triangles}});
      Tree rtree(faces(rm).first, faces(rm).second, rm);
      rtree.accelerate_distance_queries();
      const double to_parts = one_sided_mm(s.vertices_lps_mm, s.triangles, ptree);
      // Back: from the partial meshes' faces that touch no static vertex (their contact patches are interior now).
      double to_result = 0;
      for (const PartialMesh& m : parts) {
        std::vector<Triangle> outer;
        for (const Triangle& tr : m.triangles)
          if (!m.is_static[static_cast<std::size_t>(tr[0])] && !m.is_static[static_cast<std::size_t>(tr[1])] &&
              !m.is_static[static_cast<std::size_t>(tr[2])])
            outer.push_back(tr);
        to_result = std::max(to_result, one_sided_mm(m.vertices_lps_mm, outer, rtree));
      }
      std::cout << "assemble " << name << ": " << parts.size() << " meshes, path " << assemble_path_name(r.path)
                << (r.fallback_reason.empty() ? "" : " (after: " + r.fallback_reason + ")") << ", "
                << s.triangles.size() << " triangles, static " << r.static_vertices << ", loops " << r.loops
                << ", seams " << r.seams << ", junction holes " << r.junction_holes << ", band " << r.stitched_triangles
                << ", volume " << volume
                << " vs partial sum " << sum << " + gap " << gap << " = " << reference << " ("
                << 100 * (volume - reference) / reference << " %), Hausdorff " << to_parts << " / " << to_result
                << " mm, dihedral seam median/p95 " << r.dihedral.seam_median_deg << "/" << r.dihedral.seam_p95_deg
                << " vs rest " << r.dihedral.rest_median_deg << "/" << r.dihedral.rest_p95_deg << " deg ("
                << r.dihedral.seam_edges << " seam edges), smoothing " << r.smoothing_iterations << " it, max move "
                << r.smoothing_max_move_mm << " mm, zipped min angle " << r.stitch_zipped_min_angle_deg
                << " deg, meshed again " << r.stitch_resurfaced << ", " << r.wall_s << " s (deform "
                << f.deformed.wall_s << " s)\n";
      CHECK(t.closed_oriented);
      CHECK(vertex_fans_ok(s.triangles, s.vertices_lps_mm.size()));
      CHECK(t.components == 1);
      CHECK(t.euler == 2);
      CHECK_FALSE(test::cgal_self_intersects(s.vertices_lps_mm, s.triangles));
      CHECK(volume > 0);
      // The reference counts the partial meshes and the gap between facing static patches, not the voids where 3+
      // meshes meet (filled by the junction holes' fills or the union) nor the creases along contact rims (bridged by
      // every path): for "eight", whose 12 contact edges and centre are such voids, the measured excess was 1.87 %
      // (stitched with junctions; 1.5 % through the union-wide path before), so its bound is 2 %.
      CHECK(std::abs(volume - reference) <= (name == "eight" ? 0.02 : 0.01) * reference);
      // Issue 4 asks for less than one voxel both ways.
      CHECK(to_parts < f.voxel_mm);
      CHECK(to_result < f.voxel_mm);
      // The seam's 95th percentile dihedral angle is no worse than the rest's (its median is: see the report).
      if (r.dihedral.seam_edges > 0) CHECK(r.dihedral.seam_p95_deg <= r.dihedral.rest_p95_deg);
      if (parts.size() == 1) CHECK(r.path == AssemblePath::Single);
      // Every multi-mesh fixture stitches, junctions of 3 to 8 meshes included (arcs and hole fills).
      if (parts.size() > 1) CHECK(r.path == AssemblePath::Stitch);
      if (name == "three_junction" || name == "four" || name == "eight") CHECK(r.junction_holes > 0);
    }
  }
}

TEST_CASE("assemble: the contact gap of two facing unit squares 0.5 mm apart is 0.5 mm3", "[assemble]") {
  // Square A in z = 0 (two triangles, all four corners static), square B above it in z = 0.5, one corner static. Every
  // static corner of A is 0.5 from B: A gives 1/2 x (area 1) x 0.5 = 0.25. B's static corner has a third of its two
  // faces' area (1/3) and is 0.5 from A: 1/2 x 1/3 x 0.5 = 1/12.
  PartialMesh a{{{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, {{0, 1, 2}, {0, 2, 3}}, {1, 1, 1, 1}};
  PartialMesh b{{{0, 0, 0.5}, {1, 0, 0.5}, {1, 1, 0.5}, {0, 1, 0.5}}, {{0, 2, 1}, {0, 3, 2}}, {1, 0, 0, 0}};
  const ContactGap g = contact_gap({a, b});
  CHECK(g.volume_mm3 == Approx(0.25 + 1.0 / 12));
  CHECK(g.static_vertices == 5);
  CHECK(g.median_mm == Approx(0.5));
  CHECK(g.max_mm == Approx(0.5));
  // B's corner 0 moved up to z = 1.5 over A's corner 0: it is 1.5 from A, the largest distance.
  b.vertices_lps_mm[0] = {0, 0, 1.5};
  CHECK(contact_gap({a, b}).max_mm == Approx(1.5));
  CHECK(contact_gap({a}).volume_mm3 == 0.0);  // one mesh: no other to face
  a.is_static.pop_back();
  CHECK_THROWS_WITH(contact_gap({a, b}), Catch::Contains("mesh 0 has 3 static flags for 4 vertices"));
}

TEST_CASE("assemble: seam relaxation lowers the seam's dihedral angles", "[assemble]") {
  for (const std::string name : {"two", "three_row"}) {
    const std::vector<PartialMesh> parts = partial_meshes_of(test::contact_fixture(name).deformed, 0);
    const AssembleResult raw = assemble_organ(parts, name, {.smoothing_iterations = 0});
    const AssembleResult relaxed = assemble_organ(parts, name);
    REQUIRE(raw.path == AssemblePath::Stitch);
    REQUIRE(relaxed.path == AssemblePath::Stitch);
    CHECK(relaxed.smoothing_iterations > 0);
    CHECK(relaxed.dihedral.seam_median_deg < raw.dihedral.seam_median_deg);
    CHECK(relaxed.dihedral.seam_p95_deg < raw.dihedral.seam_p95_deg);
  }
}

namespace {

//! Smallest triangle angle (degrees) of each face.
std::vector<double> face_min_angles(const std::vector<Vec3>& p, const std::vector<Triangle>& tris) {
  std::vector<double> out;
  for (const Triangle& t : tris) {
    double m = 180;
    for (int k = 0; k < 3; ++k) {
      const Vec3 u = p[static_cast<std::size_t>(t[(k + 1) % 3])] - p[static_cast<std::size_t>(t[k])];
      const Vec3 w = p[static_cast<std::size_t>(t[(k + 2) % 3])] - p[static_cast<std::size_t>(t[k])];
      m = std::min(m, std::acos(std::clamp(dot(u, w) / (norm(u) * norm(w)), -1.0, 1.0)) * 180 / M_PI);
    }
    out.push_back(m);
  }
  return out;
}

}  // namespace

// A sphere with a dent pushed through its far side: the umbrella steps pull the dent back until nothing crosses,
// moving only vertices near the crossing faces.
TEST_CASE("assemble: untangle_surface resolves a dent pushed through the far side, locally", "[assemble]") {
  const QuadSphere q = make_quad_sphere(12);
  SurfaceMesh s{"", place_sphere(q, {0, 0, 0}, 10.0), q.triangles};
  // The vertex nearest +x and its first ring go 23 mm / 21 mm towards -x: through the sphere's far side (x = -10).
  std::size_t apex = 0;
  for (std::size_t v = 0; v < s.vertices_lps_mm.size(); ++v)
    if (s.vertices_lps_mm[v][0] > s.vertices_lps_mm[apex][0]) apex = v;
  std::vector<std::uint8_t> ring(s.vertices_lps_mm.size(), 0);
  for (const Triangle& t : s.triangles)
    if (t[0] == std::int32_t(apex) || t[1] == std::int32_t(apex) || t[2] == std::int32_t(apex))
      for (std::int32_t v : t) ring[static_cast<std::size_t>(v)] = 1;
  for (std::size_t v = 0; v < ring.size(); ++v)
    if (ring[v]) s.vertices_lps_mm[v][0] -= v == apex ? 23.0 : 21.0;
  REQUIRE(test::cgal_self_intersects(s.vertices_lps_mm, s.triangles));
  const UntangleResult u = untangle_surface(s, {});
  INFO("pairs " << u.pairs_before << " -> " << u.pairs_after << " in " << u.iterations_done << " steps, max move "
                << u.max_move_mm << " mm");
  CHECK(u.pairs_before > 0);
  CHECK(u.pairs_after == 0);
  CHECK_FALSE(test::cgal_self_intersects(u.positions, s.triangles));
  // Local: vertices more than 8 mm from both places of the crossing faces (the dent's +x pole, the far side's -x
  // pole) did not move.
  std::int64_t far = 0, far_moved = 0;
  const std::vector<Vec3> original = place_sphere(q, {0, 0, 0}, 10.0);
  for (std::size_t v = 0; v < original.size(); ++v)
    if (norm(original[v] - Vec3{10, 0, 0}) > 8.0 && norm(original[v] - Vec3{-10, 0, 0}) > 8.0) {
      ++far;
      far_moved += u.positions[v] != s.vertices_lps_mm[v];
    }
  CHECK(far > 300);
  CHECK(far_moved == 0);
  // A clean surface is returned as it is; bad options are named.
  const SurfaceMesh clean{"", original, q.triangles};
  const UntangleResult c = untangle_surface(clean, {});
  CHECK(c.pairs_before == 0);
  CHECK(c.positions == original);
  CHECK_THROWS_WITH(untangle_surface(clean, {.rings = 3, .max_rings = 2}),
                    Catch::Contains("need 0 <= rings <= max_rings"));
}

// From an intersection-free sphere, random steps of a cap's vertices (small ones, and pushes through the far side):
// the moved-face check gives the whole-surface verdict every time, also after moves beyond its margin.
TEST_CASE("assemble: the moved-face self-intersection check equals the whole-surface check", "[assemble]") {
  const QuadSphere q = make_quad_sphere(10);
  const std::vector<Vec3> base = place_sphere(q, {0, 0, 0}, 10.0);
  std::vector<std::uint8_t> moved(base.size(), 0);
  for (std::size_t v = 0; v < base.size(); ++v) moved[v] = base[v][0] > 6.0;  // a cap around +x
  MovedFaceCheck check(q.triangles, moved, 1.0);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  std::vector<Vec3> clean = base;
  int crossing = 0, clean_steps = 0;
  for (int step = 0; step < 40; ++step) {
    std::vector<Vec3> trial = clean;
    // Mostly a coherent inward step up to 0.4 mm with a little noise; every fifth step a push of 4-14 mm (through
    // x = -10 for some vertices).
    const double size = step % 5 == 4 ? 9.0 : 0.2, shift = size * (1 + 0.5 * U(rng));
    for (std::size_t v = 0; v < trial.size(); ++v)
      if (moved[v]) trial[v] = trial[v] + Vec3{-shift - (step % 5 == 4 ? 5.0 * U(rng) : 0.0), 0.02 * U(rng), 0.02 * U(rng)};
    const bool whole = test::cgal_self_intersects(trial, q.triangles);
    INFO("step " << step);
    CHECK(check.intersects(trial) == whole);
    if (whole) ++crossing;
    else clean = trial, ++clean_steps;
  }
  INFO(crossing << " crossing trials, " << clean_steps << " clean ones, " << check.rebases() << " collections");
  CHECK(crossing > 0);
  CHECK(clean_steps > 0);
  CHECK(check.rebases() > 1);                       // moves beyond the margin collected the candidates again
  CHECK(check.candidates() < q.triangles.size());  // and not every face is checked
  std::vector<std::uint8_t> bad = moved;
  bad.pop_back();
  CHECK_THROWS_WITH(MovedFaceCheck(q.triangles, bad, 0.5), Catch::Contains("index out of range"));
  CHECK_THROWS_WITH(MovedFaceCheck(q.triangles, moved, -1.0), Catch::Contains("margin_mm must be >= 0"));
}

// With min_angle_deg the relaxation keeps every face at or above min(bound, its angle before); without it the same
// steps on a noisy sphere thin some face below the bound (so the bound is what holds them).
TEST_CASE("assemble: seam relaxation with an angle bound keeps every face above it", "[assemble]") {
  const QuadSphere q = make_quad_sphere(16);
  SurfaceMesh s{"", place_sphere(q, {0, 0, 0}, 20.0), q.triangles};
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-0.35, 0.35);
  for (Vec3& p : s.vertices_lps_mm) p = p + Vec3{U(rng), U(rng), U(rng)};
  std::vector<std::int32_t> seam;  // a band around the equator z = 0
  for (std::size_t v = 0; v < s.vertices_lps_mm.size(); ++v)
    if (std::abs(s.vertices_lps_mm[v][2]) < 2.0) seam.push_back(static_cast<std::int32_t>(v));
  const std::vector<double> before = face_min_angles(s.vertices_lps_mm, s.triangles);
  const double bound = 30.0;
  const SeamSmoothingResult free = smooth_seam(s, seam, {.rings = 2, .iterations = 20, .taubin_mu = 0.0});
  const SeamSmoothingResult held =
      smooth_seam(s, seam, {.rings = 2, .iterations = 20, .taubin_mu = 0.0, .min_angle_deg = bound});
  const std::vector<double> a_free = face_min_angles(free.positions, s.triangles);
  const std::vector<double> a_held = face_min_angles(held.positions, s.triangles);
  std::int64_t thinned_free = 0, thinned_held = 0;
  for (std::size_t f = 0; f < before.size(); ++f) {
    const double limit = std::min(bound, before[f]) - 1e-9;
    thinned_free += a_free[f] < limit;
    thinned_held += a_held[f] < limit;
  }
  INFO("faces thinned below the bound: unbounded " << thinned_free << ", bounded " << thinned_held);
  CHECK(thinned_free > 0);
  CHECK(thinned_held == 0);
  CHECK(held.iterations_done > 0);
  CHECK(held.max_move_mm > 0.05);  // it still smooths
}

TEST_CASE("assemble: the union fallback alone also gives a valid surface for two meshes", "[assemble]") {
  const test::ContactFixture& f = test::contact_fixture("two");
  const std::vector<PartialMesh> parts = partial_meshes_of(f.deformed, 0);
  const AssembleResult r = assemble_organ(parts, "two", {.try_stitch = false});
  std::cout << "assemble two (union only): path " << assemble_path_name(r.path) << ", " << r.surface.triangles.size()
            << " triangles, volume " << r.volume_mm3 << " vs partial sum " << r.partial_volume_sum_mm3 << ", "
            << r.wall_s << " s" << (r.fallback_reason.empty() ? "" : ", reasons: " + r.fallback_reason) << "\n";
  CHECK((r.path == AssemblePath::Union || r.path == AssemblePath::UnionWide));
  const Topology t = topology(r.surface.triangles, r.surface.vertices_lps_mm.size());
  CHECK(t.closed_oriented);
  CHECK(t.euler == 2);
  CHECK(t.components == 1);
  CHECK_FALSE(test::cgal_self_intersects(r.surface.vertices_lps_mm, r.surface.triangles));
  CHECK(r.volume_mm3 >= r.partial_volume_sum_mm3);
}

TEST_CASE("assemble: the union-mask surface alone gives a valid surface near the partial meshes", "[assemble]") {
  for (const std::string name : {"two", "eight"}) {
    const test::ContactFixture& f = test::contact_fixture(name);
    const std::vector<PartialMesh> parts = partial_meshes_of(f.deformed, 0);
    const AssembleResult r = assemble_organ(
        parts, name,
        {.try_stitch = false, .try_union = false, .mask_seam_fill = SeamFill::Dilation, .voxel_mm = f.voxel_mm});
    CHECK(r.path == AssemblePath::MaskSurface);
    const Topology t = topology(r.surface.triangles, r.surface.vertices_lps_mm.size());
    CHECK(t.closed_oriented);
    CHECK(vertex_fans_ok(r.surface.triangles, r.surface.vertices_lps_mm.size()));
    CHECK(t.euler == 2);
    CHECK(t.components == 1);
    CHECK_FALSE(test::cgal_self_intersects(r.surface.vertices_lps_mm, r.surface.triangles));
    // With the dilation fill the seams, the contact creases and the voids at junctions are filled, so it encloses
    // more than the partial meshes: measured +12 % (two) and +35 % (eight) with seam gap 3 voxels and closing 1.5
    // voxels (which the phantom needs for genus 0: 1 voxel left 3-17 handles), +8.7 % and +30.9 % with the seam fill
    // anchored at the static vertices (the default since 2026-12-23), against +0.5 % and +1.5 % of the stitch and union
    // paths. The bound only catches a runaway fill; this path is the last resort.
    std::cout << "assemble " << name << " (mask surface only): " << r.surface.triangles.size() << " triangles, volume "
              << r.volume_mm3 << " vs partial sum " << r.partial_volume_sum_mm3 << ", " << r.wall_s << " s\n";
    CHECK(r.volume_mm3 > r.partial_volume_sum_mm3);
    CHECK(r.volume_mm3 < 1.45 * r.partial_volume_sum_mm3);
    // Filled by contact bridges first (the default): the gaps between the contact patches only, not the creases
    // beside them. Measured (2026-12-24): two -1.1 %, eight +0.45 % against the partial meshes plus their contact
    // gap, with the dilation fill +6.5 % and +19.5 %.
    const AssembleResult b =
        assemble_organ(parts, name, {.try_stitch = false, .try_union = false, .voxel_mm = f.voxel_mm});
    CHECK(b.path == AssemblePath::MaskSurface);
    CHECK(check_surface(b.surface).ok());
    const double reference = b.partial_volume_sum_mm3 + b.contact_gap.volume_mm3;
    std::cout << "assemble " << name << " (mask surface only, contact bridges): " << b.surface.triangles.size()
              << " triangles, volume " << b.volume_mm3 << " vs partial sum + gap " << reference << " ("
              << 100 * (b.volume_mm3 - reference) / reference << " %; dilation fill "
              << 100 * (r.volume_mm3 - reference) / reference << " %)\n";
    CHECK(b.volume_mm3 < r.volume_mm3);
    CHECK(std::abs(b.volume_mm3 - reference) < 0.02 * reference);
    // The closing thinned back to the union mask (the default, 2026-12-25) against the whole closing: it gives back
    // the creases a closing fills beside the contacts (two: -1.68 against -1.10 %, eight: -0.07 against +0.45 %), and
    // the partial meshes' free faces stay within a voxel of it (0.62 and 0.68 mm, the whole closing 0.50 and 0.56).
    CHECK(b.mask_closing_thinned);
    const AssembleResult whole = assemble_organ(
        parts, name, {.try_stitch = false, .try_union = false, .mask_thin_grow_voxels = -1, .voxel_mm = f.voxel_mm});
    CHECK(whole.path == AssemblePath::MaskSurface);
    CHECK_FALSE(whole.mask_closing_thinned);
    std::vector<SurfaceMesh> free_parts;
    for (const PartialMesh& p : parts) {
      SurfaceMesh m{"", p.vertices_lps_mm, {}};
      for (const auto& t : p.triangles)
        if (!p.is_static[t[0]] && !p.is_static[t[1]] && !p.is_static[t[2]]) m.triangles.push_back(t);
      free_parts.push_back(std::move(m));
    }
    double back_thinned = 0.0, back_whole = 0.0;
    for (const SurfaceMesh& m : free_parts) {
      back_thinned = std::max(back_thinned, surface_distance_max(m, {b.surface}, 0.25 * f.voxel_mm).max_mm);
      back_whole = std::max(back_whole, surface_distance_max(m, {whole.surface}, 0.25 * f.voxel_mm).max_mm);
    }
    std::cout << "assemble " << name << " (mask surface, whole closing): volume " << whole.volume_mm3 << " ("
              << 100 * (whole.volume_mm3 - reference) / reference << " %), back from the free faces " << back_whole
              << " mm, thinned " << back_thinned << " mm\n";
    CHECK(b.volume_mm3 < whole.volume_mm3);
    CHECK(back_thinned < f.voxel_mm);
  }
}

// The union mask kept between calls on the same grid gives the surface computed without it, and a call with another
// grid or seam fill computes (and keeps) its own.
TEST_CASE("assemble: the union-mask cache gives the same surfaces and is taken only on the same grid", "[assemble]") {
  const test::ContactFixture& f = test::contact_fixture("two");
  const std::vector<PartialMesh> parts = partial_meshes_of(f.deformed, 0);
  MaskSurfaceOptions o{.voxel_mm = 0.5 * f.voxel_mm, .seam_gap_mm = 3.0 * f.voxel_mm, .seam_anchor_mm = 0.0,
                       .closing_candidates_mm = {1.0 * f.voxel_mm, 4.0 * f.voxel_mm}};
  const MaskSurfaceResult plain = surface_from_union_mask(parts, o);
  UnionMaskCache cache;
  const MaskSurfaceResult first = surface_from_union_mask(parts, o, &cache);
  CHECK(cache.reuses == 0);
  REQUIRE(cache.entries.size() == 1);
  const MaskSurfaceResult again = surface_from_union_mask(parts, o, &cache);
  CHECK(cache.reuses == 1);
  for (const MaskSurfaceResult* r : {&first, &again}) {
    CHECK(r->surface.vertices_lps_mm == plain.surface.vertices_lps_mm);
    CHECK(r->surface.triangles == plain.surface.triangles);
    CHECK(r->mask_voxels == plain.mask_voxels);
  }
  // Another seam fill on the same grid, then another grid (one candidate: a smaller margin): computed again.
  MaskSurfaceOptions wider = o;
  wider.seam_gap_mm = 4.0 * f.voxel_mm;
  const MaskSurfaceResult w = surface_from_union_mask(parts, wider, &cache);
  CHECK(cache.reuses == 1);
  CHECK(w.mask_voxels > plain.mask_voxels);
  MaskSurfaceOptions bridged = o;  // the bridge fill instead of the dilation fill: another union mask
  bridged.seam_fill = SeamFill::Bridges;
  bridged.bridge_length_mm = 3.0 * f.voxel_mm;
  const MaskSurfaceResult br = surface_from_union_mask(parts, bridged, &cache);
  CHECK(cache.reuses == 1);
  CHECK(br.mask_voxels < plain.mask_voxels);
  MaskSurfaceOptions one = o;
  one.closing_candidates_mm = {1.0 * f.voxel_mm};
  const MaskSurfaceResult a = surface_from_union_mask(parts, one, &cache);
  const MaskSurfaceResult b = surface_from_union_mask(parts, one);
  CHECK(cache.reuses == 1);
  CHECK(a.surface.triangles == b.surface.triangles);
  CHECK(a.surface.vertices_lps_mm == b.surface.vertices_lps_mm);
}

// A fine exam's organ box at half a voxel can hold hundreds of millions of voxels; the grid cap coarsens the spacing
// instead, and the surface stays valid and close to the meshes.
TEST_CASE("assemble: the union mask's grid cap coarsens the spacing to fit and keeps a valid surface", "[assemble]") {
  const test::ContactFixture& f = test::contact_fixture("two");
  const std::vector<PartialMesh> parts = partial_meshes_of(f.deformed, 0);
  double parts_volume = 0.0;
  for (const PartialMesh& m : parts) parts_volume += test::signed_volume(m.vertices_lps_mm, m.triangles);
  MaskSurfaceOptions o{.voxel_mm = 0.5 * f.voxel_mm, .seam_gap_mm = 3.0 * f.voxel_mm, .closing_mm = 1.0 * f.voxel_mm};
  const MaskSurfaceResult fine = surface_from_union_mask(parts, o);
  CHECK(fine.grid_voxel_mm == o.voxel_mm);
  REQUIRE(fine.grid_voxels > 1000);
  o.max_grid_voxels = fine.grid_voxels;  // exactly enough: unchanged
  const MaskSurfaceResult same = surface_from_union_mask(parts, o);
  CHECK(same.grid_voxel_mm == o.voxel_mm);
  CHECK(same.surface.triangles == fine.surface.triangles);
  o.max_grid_voxels = fine.grid_voxels / 2;
  const MaskSurfaceResult coarse = surface_from_union_mask(parts, o);
  std::cout << "mask grid cap: " << fine.grid_voxels << " voxels at " << fine.grid_voxel_mm << " mm -> "
            << coarse.grid_voxels << " at " << coarse.grid_voxel_mm << " mm, " << fine.surface.triangles.size()
            << " -> " << coarse.surface.triangles.size() << " triangles\n";
  CHECK(coarse.grid_voxels <= o.max_grid_voxels);
  CHECK(coarse.grid_voxels > o.max_grid_voxels / 2);  // not coarser than needed
  // Half the voxels: at least cbrt(2) times the spacing (more: the margin is partly in voxels and grows with them).
  CHECK(coarse.grid_voxel_mm > 1.26 * o.voxel_mm);
  CHECK(coarse.grid_voxel_mm < 1.6 * o.voxel_mm);
  const Topology t = topology(coarse.surface.triangles, coarse.surface.vertices_lps_mm.size());
  CHECK(t.closed_oriented);
  CHECK(t.components == 1);
  CHECK(t.euler == 2);
  CHECK_FALSE(test::cgal_self_intersects(coarse.surface.vertices_lps_mm, coarse.surface.triangles));
  const double v_fine = test::signed_volume(fine.surface.vertices_lps_mm, fine.surface.triangles);
  const double v_coarse = test::signed_volume(coarse.surface.vertices_lps_mm, coarse.surface.triangles);
  CHECK(v_coarse > parts_volume);
  CHECK(std::abs(v_coarse - v_fine) < 0.03 * v_fine);
  CHECK(coarse.surface.triangles.size() < fine.surface.triangles.size());
  o.max_grid_voxels = -1;
  CHECK_THROWS_AS(surface_from_union_mask(parts, o), InvalidInput);
  AssembleOptions tiny;
  tiny.mask_max_mvoxels = 0.5;  // would round to a few hundred thousand voxels: refused as an option
  CHECK_THROWS_WITH(assemble_organ(parts, "two", tiny), Catch::Contains("0 (no limit) or at least 1"));
  o.max_grid_voxels = 10;  // no spacing fits: the margin alone needs more
  CHECK_THROWS_WITH(surface_from_union_mask(parts, o), Catch::Contains("no grid spacing fits 10 voxels"));
}

TEST_CASE("assemble: voxel_genus counts the handles of closed voxel sets", "[assemble]") {
  Grid g;
  g.size = {20, 14, 9};
  g.spacing_mm = {1.0, 1.0, 2.5};
  auto boxes = [&](const std::vector<std::array<int, 6>>& solid, const std::vector<std::array<int, 6>>& holes) {
    Mask m(g, 0);
    for (std::int64_t k = 0; k < g.size[2]; ++k)
      for (std::int64_t j = 0; j < g.size[1]; ++j)
        for (std::int64_t i = 0; i < g.size[0]; ++i) {
          auto in = [&](const std::array<int, 6>& b) {
            return i >= b[0] && i < b[1] && j >= b[2] && j < b[3] && k >= b[4] && k < b[5];
          };
          bool v = std::any_of(solid.begin(), solid.end(), in) && !std::any_of(holes.begin(), holes.end(), in);
          m.at(i, j, k) = v ? 1 : 0;
        }
    return m;
  };
  CHECK(voxel_genus(Mask(g, 0)) == 0);
  CHECK(voxel_genus(boxes({{2, 8, 2, 8, 1, 6}}, {})) == 0);                    // solid box
  CHECK(voxel_genus(boxes({{0, 20, 0, 14, 0, 9}}, {})) == 0);                  // touching every grid border
  CHECK(voxel_genus(boxes({{2, 8, 2, 8, 1, 6}}, {{4, 6, 4, 6, 0, 9}})) == 1);  // a hole through along k
  CHECK(voxel_genus(boxes({{2, 18, 2, 8, 1, 6}}, {{4, 6, 4, 6, 0, 9}, {12, 14, 4, 6, 0, 9}})) == 2);  // two holes
  CHECK(voxel_genus(boxes({{2, 8, 2, 8, 1, 6}, {10, 16, 2, 8, 1, 6}}, {{4, 6, 4, 6, 0, 9}})) == 1);   // + a box
  CHECK(voxel_genus(boxes({{2, 8, 2, 8, 1, 6}}, {{4, 6, 0, 14, 2, 4}})) == 1);  // a tunnel along j
  CHECK(voxel_genus(boxes({{2, 8, 2, 8, 1, 6}}, {{4, 6, 0, 5, 2, 4}})) == 0);   // a dead-end pit, no handle
  // A ring closed only through one diagonal (edge-sharing) pair still counts as a handle: closed cubes are
  // 26-connected.
  Mask ring = boxes({{2, 8, 2, 8, 1, 2}}, {{3, 7, 3, 7, 0, 9}});
  CHECK(voxel_genus(ring) == 1);
  ring.at(2, 5, 1) = 0;  // cut the left side: a C, no handle
  CHECK(voxel_genus(ring) == 0);
  ring.at(1, 5, 1) = 1;  // bridge the cut by one voxel that touches either end along an edge only
  CHECK(voxel_genus(ring) == 1);
  CHECK(voxel_genus(ring, 6) == 0);  // face adjacency: the bridge voxel is a component of its own
  // The 6-connected count on the same shapes as above, where no contact is edge- or corner-only.
  CHECK(voxel_genus(Mask(g, 0), 6) == 0);
  CHECK(voxel_genus(boxes({{2, 8, 2, 8, 1, 6}}, {}), 6) == 0);
  CHECK(voxel_genus(boxes({{0, 20, 0, 14, 0, 9}}, {}), 6) == 0);
  CHECK(voxel_genus(boxes({{2, 8, 2, 8, 1, 6}}, {{4, 6, 4, 6, 0, 9}}), 6) == 1);
  CHECK(voxel_genus(boxes({{2, 18, 2, 8, 1, 6}}, {{4, 6, 4, 6, 0, 9}, {12, 14, 4, 6, 0, 9}}), 6) == 2);
  CHECK(voxel_genus(boxes({{2, 8, 2, 8, 1, 6}}, {{4, 6, 0, 14, 2, 4}}), 6) == 1);
  CHECK(voxel_genus(boxes({{2, 8, 2, 8, 1, 6}}, {{4, 6, 0, 5, 2, 4}}), 6) == 0);
  // Two boxes touching along one edge: one 26-component, two 6-components; no handle either way.
  Mask two = boxes({{2, 5, 2, 5, 1, 6}, {5, 8, 5, 8, 1, 6}}, {});
  CHECK(voxel_genus(two) == 0);
  CHECK(voxel_genus(two, 6) == 0);
  CHECK_THROWS_AS(voxel_genus(two, 18), InvalidInput);
}

// The union masks keep their dilations as levels instead of a distance transform: the same closings, byte for byte.
TEST_CASE("assemble: dilation levels give the distance transform's dilations and the same closings", "[assemble]") {
  Grid g;
  g.size = {23, 17, 11};
  g.spacing_mm = {0.45, 0.45, 0.45};  // not a binary fraction: squared distances are rounded
  std::mt19937 rng(7);
  Mask m(g, 0);
  for (auto& v : m.voxels) v = (rng() % 1000) < 8 ? 1 : 0;
  m.voxels[m.linear(11, 8, 5)] = 1;
  const std::vector<double> radii{1.35, 0.45, 0.0, 1.35, 1.8, -1.0, 0.9};
  Image<double> work;
  const DilationLevels levels = dilation_levels(m, radii, work);
  REQUIRE(levels.radii_mm == std::vector<double>{0.45, 0.9, 1.35, 1.8});  // > 0, sorted, distinct
  CHECK(levels.index_of(1.35) == 2);
  CHECK(levels.index_of(1.3500000001) == -1);
  CHECK(levels.index_of(0.0) == -1);
  const Image<double> d2 = squared_distance_transform_mm2(m);
  std::size_t reached_by_largest = 0;
  for (int c = 0; c < 4; ++c) {
    const double r = levels.radii_mm[static_cast<std::size_t>(c)];
    for (std::size_t i = 0; i < m.voxels.size(); ++i) {
      const bool dilated = d2.voxels[i] <= r * r;
      if ((levels.level[i] <= c) != dilated) FAIL("voxel " << i << ", radius " << r);
      reached_by_largest += c == 3 && dilated;
    }
  }
  CHECK(reached_by_largest > m.voxels.size() / 2);
  CHECK(reached_by_largest < m.voxels.size());  // some voxel is beyond every radius: level 4
  // close_and_fill with the levels, and without them (its own transform), against a closing built here: the
  // dilation from this test's transform, the erosion from the transform of its complement, then every background
  // voxel not 6-connected to the border filled. 2.25 mm is not among the levels' radii.
  auto reference = [&](double r) {
    Mask outside(g, 0);
    for (std::size_t i = 0; i < m.voxels.size(); ++i) outside.voxels[i] = d2.voxels[i] <= r * r ? 0 : 1;
    const Image<double> d_out = squared_distance_transform_mm2(outside);
    Mask closed(g, 0);
    for (std::size_t i = 0; i < m.voxels.size(); ++i) closed.voxels[i] = d_out.voxels[i] > r * r ? 1 : 0;
    std::vector<std::uint8_t> reached(m.voxels.size(), 0);
    std::vector<Index3> stack;
    for (std::int64_t k = 0; k < g.size[2]; ++k)
      for (std::int64_t j = 0; j < g.size[1]; ++j)
        for (std::int64_t i = 0; i < g.size[0]; ++i)
          if (i == 0 || j == 0 || k == 0 || i == g.size[0] - 1 || j == g.size[1] - 1 || k == g.size[2] - 1)
            stack.push_back({i, j, k});
    while (!stack.empty()) {
      const Index3 p = stack.back();
      stack.pop_back();
      if (p[0] < 0 || p[1] < 0 || p[2] < 0 || p[0] >= g.size[0] || p[1] >= g.size[1] || p[2] >= g.size[2]) continue;
      const std::size_t l = closed.linear(p[0], p[1], p[2]);
      if (closed.voxels[l] || reached[l]) continue;
      reached[l] = 1;
      for (int a = 0; a < 3; ++a)
        for (const int s : {-1, 1}) {
          Index3 q = p;
          q[a] += s;
          stack.push_back(q);
        }
    }
    for (std::size_t l = 0; l < reached.size(); ++l)
      if (!reached[l]) closed.voxels[l] = 1;
    return closed;
  };
  VoxelScratch scratch;
  int changed = 0;
  for (const double r : {0.45, 1.35, 1.8, 2.25}) {
    INFO("radius " << r);
    const Mask want = reference(r);
    Mask a = m, b = m;
    close_and_fill(a, r, &levels, scratch);
    close_and_fill(b, r, nullptr, scratch);
    CHECK(a.voxels == want.voxels);
    CHECK(b.voxels == want.voxels);
    changed += want.voxels != m.voxels;
  }
  CHECK(changed >= 2);  // the larger closings join neighbouring voxels
  DilationLevels wrong = levels;
  wrong.level.pop_back();
  Mask c = m;
  CHECK_THROWS_AS(close_and_fill(c, 1.35, &wrong, scratch), InvalidInput);
  std::vector<double> many;
  for (int i = 1; i <= 255; ++i) many.push_back(0.01 * i);
  const DilationLevels none = dilation_levels(m, many, work);  // more than a byte holds: no levels
  CHECK(none.radii_mm.empty());
  CHECK(none.index_of(0.01) == -1);
}

TEST_CASE("assemble: voxel_genus agrees with a voxel-by-voxel count on random masks", "[assemble]") {
  // The reference: the cubical complex's Euler characteristic and the components, each voxel looked up with bounds
  // checks, components by a plain voxel flood fill. voxel_genus reads padded rows in slabs of k and fills by runs.
  auto reference = [](const Mask& m, int connectivity) {
    const Index3 n = m.grid.size;
    auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
      return i >= 0 && j >= 0 && k >= 0 && i < n[0] && j < n[1] && k < n[2] && m.at(i, j, k) != 0;
    };
    std::int64_t chi = 0;
    if (connectivity == 26) {
      for (std::int64_t k = 0; k <= n[2]; ++k)
        for (std::int64_t j = 0; j <= n[1]; ++j)
          for (std::int64_t i = 0; i <= n[0]; ++i) {
            bool any = false;
            for (int c = 0; c < 8; ++c) any = any || at(i - (c & 1), j - ((c >> 1) & 1), k - (c >> 2));
            chi -= at(i, j, k);                                                               // cube
            chi += any;                                                                       // lattice vertex
            chi -= at(i, j, k) || at(i, j - 1, k) || at(i, j, k - 1) || at(i, j - 1, k - 1);  // edges
            chi -= at(i, j, k) || at(i - 1, j, k) || at(i, j, k - 1) || at(i - 1, j, k - 1);
            chi -= at(i, j, k) || at(i - 1, j, k) || at(i, j - 1, k) || at(i - 1, j - 1, k);
            chi += (at(i, j, k) || at(i - 1, j, k)) + (at(i, j, k) || at(i, j - 1, k)) +
                   (at(i, j, k) || at(i, j, k - 1));  // faces
          }
    } else {
      // A cell per set of 1, 2, 4 or 8 set voxels spanning a unit box along the axes in `axes` (bit a: axis a).
      for (int axes = 0; axes < 8; ++axes) {
        const int dim = (axes & 1) + ((axes >> 1) & 1) + (axes >> 2);
        for (std::int64_t k = 0; k < n[2]; ++k)
          for (std::int64_t j = 0; j < n[1]; ++j)
            for (std::int64_t i = 0; i < n[0]; ++i) {
              bool all = true;
              for (int c = 0; c < 8; ++c)
                if ((c & ~axes) == 0) all = all && at(i + (c & 1), j + ((c >> 1) & 1), k + (c >> 2));
              chi += all ? (dim % 2 == 0 ? 1 : -1) : 0;
            }
      }
    }
    std::vector<std::uint8_t> seen(m.voxels.size(), 0);
    std::int64_t components = 0;
    for (std::int64_t k0 = 0; k0 < n[2]; ++k0)
      for (std::int64_t j0 = 0; j0 < n[1]; ++j0)
        for (std::int64_t i0 = 0; i0 < n[0]; ++i0) {
          if (!at(i0, j0, k0) || seen[m.linear(i0, j0, k0)]) continue;
          ++components;
          std::vector<Index3> stack{{i0, j0, k0}};
          seen[m.linear(i0, j0, k0)] = 1;
          while (!stack.empty()) {
            const Index3 c = stack.back();
            stack.pop_back();
            for (int d = 0; d < 27; ++d) {
              const std::int64_t di = d % 3 - 1, dj = (d / 3) % 3 - 1, dk = d / 9 - 1;
              if (connectivity == 6 && std::abs(di) + std::abs(dj) + std::abs(dk) != 1) continue;
              const std::int64_t a = c[0] + di, b = c[1] + dj, e = c[2] + dk;
              if (at(a, b, e) && !seen[m.linear(a, b, e)]) seen[m.linear(a, b, e)] = 1, stack.push_back({a, b, e});
            }
          }
        }
    return components - chi;
  };
  std::mt19937 rng(7);
  int with_handles = 0, with_cavities = 0;
  for (const Index3 size : {Index3{13, 7, 5}, Index3{1, 9, 4}, Index3{6, 1, 1}, Index3{17, 11, 3}, Index3{9, 9, 9}})
    for (const double density : {0.15, 0.45, 0.7, 0.9}) {
      Grid g;
      g.size = size;
      Mask m(g, 0);
      std::bernoulli_distribution set(density);
      for (auto& v : m.voxels) v = set(rng) ? 1 : 0;
      for (const int connectivity : {6, 26}) {
        INFO(size[0] << "x" << size[1] << "x" << size[2] << " density " << density << " connectivity " << connectivity);
        const std::int64_t expected = reference(m, connectivity);
        CHECK(voxel_genus(m, connectivity) == expected);
        with_handles += expected > 0;
        with_cavities += expected < 0;
      }
    }
  CHECK(with_handles > 5);  // the masks do exercise handles and cavities, not only genus 0
  CHECK(with_cavities > 1);
}

TEST_CASE("assemble: every path disabled throws a TopologyError with the reasons", "[assemble]") {
  const test::ContactFixture& f = test::contact_fixture("two");
  const std::vector<PartialMesh> parts = partial_meshes_of(f.deformed, 0);
  CHECK_THROWS_AS(assemble_organ(parts, "two", {.try_stitch = false, .try_union = false, .try_mask_surface = false}),
                  TopologyError);
  CHECK_THROWS_AS(assemble_organ({}, "none"), InvalidInput);
}

TEST_CASE("assemble explore: seam smoothing parameters", "[.assemble_explore]") {
  for (const std::string name : {"two", "three_row"}) {
    const std::vector<PartialMesh> parts = partial_meshes_of(test::contact_fixture(name).deformed, 0);
    const double gap = gap_band_mm3(parts);
    for (double mu : {0.0, -0.53})
      for (int rings : {2, 3, 4})
        for (int it : {6, 12, 25, 50}) {
          AssembleOptions o;
          o.smoothing_taubin_mu = mu;
          std::cout << "mu " << mu << " ";
          o.smoothing_rings = rings;
          o.smoothing_iterations = it;
          const AssembleResult r = assemble_organ(parts, name, o);
          std::cout << name << " rings " << rings << " it " << r.smoothing_iterations << "/" << it << ": seam "
                    << r.dihedral.seam_median_deg << "/" << r.dihedral.seam_p95_deg << " rest "
                    << r.dihedral.rest_median_deg << "/" << r.dihedral.rest_p95_deg << ", volume error "
                    << 100 * (r.volume_mm3 - r.partial_volume_sum_mm3 - gap) / (r.partial_volume_sum_mm3 + gap)
                    << " %, max move " << r.smoothing_max_move_mm << "\n";
        }
  }
}

TEST_CASE("assemble explore: union margins", "[.assemble_explore]") {
  for (const std::string name : {"three_junction", "four", "eight"}) {
    const std::vector<PartialMesh> parts = partial_meshes_of(test::contact_fixture(name).deformed, 0);
    const double gap = gap_band_mm3(parts);
    for (double margin : {0.2, 0.4, 0.6, 0.8, 1.0, 1.3, 1.6, 2.0}) {
      AssembleOptions o;
      o.try_stitch = false;
      o.union_margin_mm = margin;
      try {
        const AssembleResult r = assemble_organ(parts, name, o);
        std::cout << name << " margin " << margin << ": " << assemble_path_name(r.path) << " volume error "
                  << 100 * (r.volume_mm3 - r.partial_volume_sum_mm3 - gap) / (r.partial_volume_sum_mm3 + gap)
                  << " %, p95 " << r.dihedral.seam_p95_deg << "/" << r.dihedral.rest_p95_deg << "\n";
      } catch (const std::exception& e) {
        std::cout << name << " margin " << margin << ": failed\n";
      }
    }
  }
}

TEST_CASE("assemble: contact bridges fill the gap between two facing contact patches and nothing beside it",
          "[assemble]") {
  // Two 4 mm cubes of 1 mm quads, A below B with a 1 mm gap (z 4 to 5); A's top and B's bottom vertices are static.
  const auto part = [](const SurfaceMesh& s, double static_z) {
    PartialMesh p{s.vertices_lps_mm, s.triangles, {}};
    for (const Vec3& v : p.vertices_lps_mm) p.is_static.push_back(std::abs(v[2] - static_z) < 1e-9);
    return p;
  };
  const std::vector<PartialMesh> parts = {part(test::box({0, 0, 0}, {4, 4, 4}, 4, "a"), 4.0),
                                          part(test::box({0, 0, 5}, {4, 4, 9}, 4, "b"), 5.0)};
  Grid grid;
  grid.origin_mm = {-1, -1, -1};
  grid.spacing_mm = {0.25, 0.25, 0.25};
  grid.size = {25, 25, 45};
  Mask mask(grid, 0);
  const ContactBridgeResult r = add_contact_bridges(mask, parts, {.max_length_mm = 3.0});
  CHECK(r.bridged_faces == 64);  // 32 static triangles on each side
  CHECK(r.too_long == 0);
  std::int64_t set = 0, inside = 0, outside_set = 0;
  for (std::int64_t k = 0; k < grid.size[2]; ++k)
    for (std::int64_t j = 0; j < grid.size[1]; ++j)
      for (std::int64_t i = 0; i < grid.size[0]; ++i) {
        const Vec3 x = grid.index_to_lps({double(i), double(j), double(k)});
        const bool on = mask.voxels[static_cast<std::size_t>(i + grid.size[0] * (j + grid.size[1] * k))] != 0;
        set += on;
        // Strictly inside the gap: set. Beyond the gap lengthened by half a voxel at both ends (z 3.875 to 5.125),
        // with a margin: never set.
        const bool in_gap = x[0] > 0.01 && x[0] < 3.99 && x[1] > 0.01 && x[1] < 3.99 && x[2] > 4.01 && x[2] < 4.99;
        const bool near_gap = x[0] > -0.01 && x[0] < 4.01 && x[1] > -0.01 && x[1] < 4.01 && x[2] > 3.86 && x[2] < 5.14;
        if (in_gap) inside += on ? 0 : 1;
        if (!near_gap) outside_set += on;
      }
  CHECK(inside == 0);       // no voxel of the gap left out
  CHECK(outside_set == 0);  // none beside it
  CHECK(set == r.added_voxels);
  // The dilation fill (organ_mask), here 1.5 mm wide, also fills beside the gap, around the rims.
  const OrganMaskResult d = organ_mask(
      {{"", parts[0].vertices_lps_mm, parts[0].triangles}, {"", parts[1].vertices_lps_mm, parts[1].triangles}}, grid,
      {.seam_gap_mm = 1.5});
  const auto at = [&](const Mask& m, const Vec3& p) {
    const Vec3 ijk = grid.lps_to_index(p);
    return m.voxels[static_cast<std::size_t>(
        std::lround(ijk[0]) + grid.size[0] * (std::lround(ijk[1]) + grid.size[1] * std::lround(ijk[2])))];
  };
  CHECK(at(d.mask, {4.5, 2.0, 4.5}) != 0);
  CHECK(at(mask, {4.5, 2.0, 4.5}) == 0);
  CHECK(at(mask, {2.0, 2.0, 4.5}) != 0);
  // Bridges longer than max_length_mm are left out; bad options are refused.
  Mask none(grid, 0);
  const ContactBridgeResult s = add_contact_bridges(none, parts, {.max_length_mm = 0.5});
  CHECK(s.bridged_faces == 0);
  CHECK(s.too_long == 64);
  CHECK(s.added_voxels == 0);
  CHECK_THROWS_WITH(add_contact_bridges(none, parts, {.max_length_mm = 0.0}), Catch::Contains("max_length_mm"));
  none.voxels.pop_back();
  CHECK_THROWS_WITH(add_contact_bridges(none, parts, {.max_length_mm = 1.0}), Catch::Contains("do not fit its grid"));
}

// The screened mask surface climbs the closings with each seam fill and meshes, of the fields without a handle by the
// screen, the one that adds the least volume. A groove cut across both contact patches (the meshes pushed apart there,
// their static flags cleared) splits the contact in two, so the contact bridges leave a tunnel through it at small
// closings, which the dilation fill (voxels near both meshes) closes at once and the bridges only at a wider closing.
TEST_CASE("assemble: the screened mask surface meshes the handle-free field of least volume", "[assemble]") {
  const test::ContactFixture& f = test::contact_fixture("two");
  std::vector<PartialMesh> parts = partial_meshes_of(f.deformed, 0);
  Vec3 centre{0, 0, 0};
  double n = 0;
  for (const PartialMesh& p : parts)
    for (std::size_t v = 0; v < p.vertices_lps_mm.size(); ++v)
      if (p.is_static[v]) centre = centre + p.vertices_lps_mm[v], n += 1;
  REQUIRE(n > 0);
  centre = (1.0 / n) * centre;
  double patch = 0.0;
  for (const PartialMesh& p : parts)
    for (std::size_t v = 0; v < p.vertices_lps_mm.size(); ++v)
      if (p.is_static[v]) patch = std::max(patch, norm(p.vertices_lps_mm[v] - centre));
  // The dimple: within hole_mm of the centre each mesh is pushed back toward its own centroid, by up to depth_mm.
  // The groove: within groove_mm of a plane through the centre and the axis between the meshes each mesh is pushed
  // back toward its own centroid, by up to depth_mm, and loses its static flags there.
  Vec3 own[2];
  for (int m = 0; m < 2; ++m) {
    own[m] = {0, 0, 0};
    for (const Vec3& x : parts[static_cast<std::size_t>(m)].vertices_lps_mm) own[m] = own[m] + x;
    own[m] = (1.0 / static_cast<double>(parts[static_cast<std::size_t>(m)].vertices_lps_mm.size())) * own[m];
  }
  const Vec3 axis = (1.0 / norm(own[1] - own[0])) * (own[1] - own[0]);
  Vec3 side = cross(axis, Vec3{1, 0, 0});
  if (norm(side) < 0.5) side = cross(axis, Vec3{0, 1, 0});
  side = (1.0 / norm(side)) * side;
  const double groove_mm = 1.5 * f.voxel_mm, depth_mm = 2.0 * f.voxel_mm;
  std::int64_t cleared = 0;
  for (int m = 0; m < 2; ++m) {
    PartialMesh& p = parts[static_cast<std::size_t>(m)];
    const Vec3 back = (m == 0 ? -1.0 : 1.0) * axis;
    for (std::size_t v = 0; v < p.vertices_lps_mm.size(); ++v) {
      const Vec3 d = p.vertices_lps_mm[v] - centre;
      const double off = std::abs(dot(d, side));
      if (off >= groove_mm || norm(d) > 1.5 * patch) continue;
      const double t = off / groove_mm;
      p.vertices_lps_mm[v] = p.vertices_lps_mm[v] + depth_mm * (1.0 - t * t) * back;
      if (p.is_static[v]) p.is_static[v] = 0, ++cleared;
    }
  }
  const double h = f.voxel_mm;
  const MaskSurfaceOptions o{.voxel_mm = 0.5 * h,
                             .seam_gap_mm = 3.0 * h,
                             .seam_anchor_mm = 0.0,
                             .seam_fill = SeamFill::BridgesFirst,
                             .bridge_length_mm = 3.0 * h,
                             .closing_candidates_mm = {0.25 * h, 0.5 * h, 1.0 * h, 1.5 * h, 2.25 * h, 3.0 * h},
                             .skip_if_handles = true};
  const MaskSurfaceResult r = surface_from_union_mask(parts, o);
  std::cout << "screened mask surface, contact patch radius " << patch << " mm, groove " << groove_mm << " mm ("
            << cleared << " static flags cleared): candidates";
  for (const MaskCandidate& c : r.candidates)
    std::cout << " " << (c.fill == SeamFill::Bridges ? "bridges" : "dilation") << " at " << c.closing_mm / h
              << " voxels: genus " << c.voxel_genus << ", " << c.level_voxels << " voxels;";
  std::cout << " meshed " << (r.seam_fill == SeamFill::Bridges ? "bridges" : "dilation") << " at " << r.closing_mm / h
            << " voxels\n";
  // Measured (2026-12-25): bridges genus 1 at 0.25, 0.5 and 1 voxel, genus 0 at 1.5 (38 445 voxels); the dilation
  // fill genus 0 at 0.25 (41 816), which the first handle-free field alone would have meshed.
  REQUIRE(r.candidates.size() >= 3);
  CHECK(r.candidates[0].fill == SeamFill::Bridges);
  CHECK(r.candidates[0].voxel_genus > 0);
  CHECK(r.candidates[1].fill == SeamFill::Dilation);
  CHECK(r.candidates[1].voxel_genus == 0);
  CHECK(r.seam_fill == SeamFill::Bridges);
  CHECK(r.closing_mm > o.closing_candidates_mm[0]);
  CHECK(r.prescreen_genus == 0);
  std::int64_t least = std::numeric_limits<std::int64_t>::max();
  for (const MaskCandidate& c : r.candidates)
    if (c.voxel_genus <= 0) least = std::min(least, c.level_voxels);
  CHECK(r.level_voxels == least);
  CHECK(r.level_voxels < r.candidates[1].level_voxels);
  // Here the bridges close before they hold the dilation fill's voxels, so nothing is computed past the meshed field,
  // and that field alone is flagged.
  CHECK(r.candidates.back().closing_mm == r.closing_mm);
  CHECK(r.candidates.back().meshed);
  CHECK(std::count_if(r.candidates.begin(), r.candidates.end(), [](const MaskCandidate& c) { return c.meshed; }) == 1);
  // The ladder must ascend for the climbing to stop where it does.
  MaskSurfaceOptions unsorted = o;
  unsorted.closing_candidates_mm = {1.0 * h, 0.5 * h};
  CHECK_THROWS_WITH(surface_from_union_mask(parts, unsorted), Catch::Contains("must ascend"));
  CHECK(check_surface(r.surface).ok());
  // The dilation fill's surface at the first closing (what was meshed before) encloses more.
  MaskSurfaceOptions dilation = o;
  dilation.seam_fill = SeamFill::Dilation;
  dilation.skip_if_handles = false;  // the first closing, on the same grid
  const MaskSurfaceResult d = surface_from_union_mask(parts, dilation);
  REQUIRE(check_surface(d.surface).ok());
  CHECK(d.level_voxels == r.candidates[1].level_voxels);
  const double v_bridges = test::signed_volume(r.surface.vertices_lps_mm, r.surface.triangles);
  const double v_dilation = test::signed_volume(d.surface.vertices_lps_mm, d.surface.triangles);
  std::cout << "  enclosed: bridges " << v_bridges << " mm^3, dilation fill " << v_dilation << " mm^3\n";
  CHECK(v_bridges < v_dilation);
  // The assemble stage's ladder from half a voxel with the bridges alone: the closings whose fields keep handles by
  // the screen are not meshed (the first one was, until 2026-12-25, and never gave a valid surface on the real organs).
  const AssembleResult a = assemble_organ(parts, "groove",
                                          {.try_stitch = false,
                                           .try_union = false,
                                           .mask_closing_voxels = 0.5,
                                           .mask_seam_fill = SeamFill::Bridges,
                                           .voxel_mm = h});
  CHECK(a.path == AssemblePath::MaskSurface);
  CHECK(check_surface(a.surface).ok());
  REQUIRE_FALSE(a.mask_candidates.empty());
  CHECK(a.mask_candidates.front().voxel_genus > 0);
  std::int64_t meshed = 0;
  for (const auto& c : a.mask_candidates) {
    if (c.meshed) CHECK(c.voxel_genus <= 0);
    meshed += c.meshed;
  }
  CHECK(meshed >= 1);
}

// Where two organs meet, the segment stage can pin vertices as static without recording a contact pair between the
// organs (repeated set-backs). They face no mesh of their own organ: partial_meshes_of keeps them on the surface when
// another organ's mesh is nearer than any of their own. Three spheres in a row, the last one taken as another organ.
TEST_CASE("assemble: static vertices nearer another organ's mesh stay on the organ's surface", "[assemble]") {
  DeformResult d = test::contact_fixture("three_row").deformed;
  REQUIRE(d.meshes.size() == 3);
  const std::vector<PartialMesh> before = partial_meshes_of(d, 0);
  d.meshes[2].organ = 1;
  d.organ_contacts.clear();  // no pair recorded between the organs
  const std::vector<PartialMesh> parts = partial_meshes_of(d, 0);
  REQUIRE(parts.size() == 2);
  auto count = [](const PartialMesh& p) { return std::count(p.is_static.begin(), p.is_static.end(), 1); };
  // The first mesh touches only the middle one: unchanged. The middle one keeps its contact with the first and drops
  // the one with the third.
  CHECK(parts[0].is_static == before[0].is_static);
  auto centroid = [](const std::vector<Vec3>& p) {
    Vec3 c{0, 0, 0};
    for (const Vec3& x : p) c = c + x;
    return (1.0 / static_cast<double>(p.size())) * c;
  };
  const Vec3 first = centroid(d.meshes[0].positions_lps_mm), third = centroid(d.meshes[2].positions_lps_mm);
  std::int64_t toward_first = 0, toward_third = 0;
  for (std::size_t v = 0; v < before[1].is_static.size(); ++v) {
    if (!before[1].is_static[v]) continue;
    const Vec3& x = before[1].vertices_lps_mm[v];
    const bool first_side = norm(x - first) < norm(x - third);
    (first_side ? toward_first : toward_third) += 1;
    INFO("vertex " << v << " at " << x[0] << ", " << x[1] << ", " << x[2]);
    CHECK(parts[1].is_static[v] == (first_side ? 1 : 0));
  }
  CHECK(toward_first > 20);
  CHECK(toward_third > 20);
  CHECK(count(parts[1]) == toward_first);
  // The organ's contact gap is then that of its own contact alone, and its surface is valid.
  const ContactGap gap = contact_gap(parts);
  const ContactGap own = contact_gap({before[0], before[1]});
  std::cout << "two organs: static vertices of the middle mesh " << toward_first + toward_third << " -> "
            << count(parts[1]) << "; contact gap max " << own.max_mm << " -> " << gap.max_mm << " mm, "
            << own.volume_mm3 << " -> " << gap.volume_mm3 << " mm^3\n";
  CHECK(gap.max_mm < own.max_mm + 1e-9);
  const AssembleResult r =
      assemble_organ(parts, "first two", {.voxel_mm = test::contact_fixture("three_row").voxel_mm});
  CHECK(check_surface(r.surface).ok());
}
