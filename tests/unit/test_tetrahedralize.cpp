// Tetrahedralize stage core (stages/tetrahedralize/tetgen_mesh.h): TetGen on icospheres and voxel-built concave and
// touching shapes, checked by the independent quality / conformity module and hand-computed volumes.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <set>

#include "pipeline/errors.h"
#include "stages/segment/quad_sphere.h"
#include "stages/tetrahedralize/tet_regions.h"
#include "stages/tetrahedralize/tetgen_mesh.h"
#include "stages/segment/rasterize.h"  // enclosed_volume_mm3, point_inside
#include "stages/validate/tet_quality.h"
#include "support/volume_client_fixtures.h"

using namespace psm;

namespace {

using psm::volume_test::icosphere;  // icosahedron subdivided `level` times, projected onto the sphere

using Voxel = std::array<int, 3>;

//! Closed surface of a union of cubes (edge s mm, voxel (i,j,k) = [i,i+1]x... * s + origin), 2 triangles per exposed
//! face, split along the diagonal through the face's lexicographically smallest corner (so two organs' surfaces on a
//! shared face are made of identical triangles).
SurfaceMesh voxel_surface(const std::vector<Voxel>& voxels, double s, const Vec3& origin, const std::string& organ) {
  const std::set<Voxel> filled(voxels.begin(), voxels.end());
  SurfaceMesh out;
  out.organ = organ;
  std::map<Voxel, std::int32_t> index;
  const auto vertex = [&](const Voxel& p) {
    auto [it, fresh] = index.try_emplace(p, static_cast<std::int32_t>(out.vertices_lps_mm.size()));
    if (fresh) out.vertices_lps_mm.push_back(origin + s * Vec3{double(p[0]), double(p[1]), double(p[2])});
    return it->second;
  };
  for (const Voxel& v : voxels)
    for (int a = 0; a < 3; ++a)
      for (int sign : {-1, 1}) {
        Voxel n = v;
        n[a] += sign;
        if (filled.count(n)) continue;
        const int u = (a + 1) % 3, w = (a + 2) % 3;
        Voxel p0 = v;
        if (sign > 0) p0[a] += 1;
        Voxel p1 = p0, p2 = p0, p3 = p0;
        p1[u] += 1;
        p2[u] += 1;
        p2[w] += 1;
        p3[w] += 1;
        std::array<Voxel, 4> q = sign > 0 ? std::array<Voxel, 4>{p0, p1, p2, p3} : std::array<Voxel, 4>{p0, p3, p2, p1};
        int m = 0;
        for (int i = 1; i < 4; ++i)
          if (q[i] < q[m]) m = i;
        const std::int32_t i0 = vertex(q[m]), i1 = vertex(q[(m + 1) % 4]), i2 = vertex(q[(m + 2) % 4]),
                           i3 = vertex(q[(m + 3) % 4]);
        out.triangles.push_back({i0, i1, i2});
        out.triangles.push_back({i0, i2, i3});
      }
  return out;
}

std::vector<Voxel> box_voxels(const Voxel& lo, const Voxel& hi) {
  std::vector<Voxel> v;
  for (int i = lo[0]; i < hi[0]; ++i)
    for (int j = lo[1]; j < hi[1]; ++j)
      for (int k = lo[2]; k < hi[2]; ++k) v.push_back({i, j, k});
  return v;
}

//! Runs fn with fd 1 redirected to a temporary file and returns what reached fd 1.
template <class Fn>
std::string capture_fd1(Fn&& fn) {
  std::fflush(stdout);
  std::cout.flush();
  FILE* tmp = std::tmpfile();
  REQUIRE(tmp != nullptr);
  const int saved = ::dup(1);
  ::dup2(::fileno(tmp), 1);
  try {
    fn();
  } catch (...) {
    std::fflush(stdout);
    ::dup2(saved, 1);
    ::close(saved);
    std::fclose(tmp);
    throw;
  }
  std::fflush(stdout);
  ::dup2(saved, 1);
  ::close(saved);
  std::rewind(tmp);
  std::string text;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, tmp)) > 0) text.append(buf, n);
  std::fclose(tmp);
  return text;
}

//! The invariants every default mesh must satisfy, measured by the quality module.
void check_default_quality(const TetMesh& m) {
  const TetQualityReport q = tet_quality_report(m);
  INFO("tets " << q.tet_count << ", min dihedral " << q.min_dihedral_deg.min << ", max radius-edge "
               << q.radius_edge_ratio.max);
  CHECK(q.tet_count > 0);
  CHECK(q.inverted_count == 0);
  CHECK(q.zero_volume_count == 0);
  CHECK(q.min_dihedral_deg.min >= 10.0);
  CHECK(q.radius_edge_ratio.max <= 2.0);
}

}  // namespace

TEST_CASE("icosphere: positive tets, quality, volume equals the surface's enclosed volume, boundary kept", "[tetgen]") {
  const SurfaceMesh s = icosphere(3, 20.0, {10, -5, 3}, "liver");
  const TetrahedralizeResult r = tetrahedralize({s}, {});
  REQUIRE(r.parts.size() == 1);
  const TetMeshPart& p = r.parts[0];
  CHECK(r.switches == "pYq1.5/10AO2z");
  CHECK(p.mesh.organs == std::vector<std::string>{"liver"});
  CHECK(r.tet_count == p.mesh.tets.size());
  CHECK(r.tets_per_organ == std::vector<std::size_t>{p.mesh.tets.size()});
  for (std::int32_t g : p.mesh.region) CHECK(g == 0);
  check_default_quality(p.mesh);
  CHECK(r.quality_target_met == r.warnings.empty());
  const double surf = enclosed_volume_mm3(s);
  CHECK(surf < 4.0 / 3.0 * M_PI * 8000.0);           // an inscribed polyhedron
  CHECK(surf > 0.97 * 4.0 / 3.0 * M_PI * 8000.0);    // level 3: within 3 % of the sphere
  const TetQualityReport q = tet_quality_report(p.mesh);
  CHECK(q.total_volume_mm3 == Approx(surf).epsilon(0.005));
  // -Y: the boundary is exactly the input triangulation (1280 triangles), on the surface.
  CHECK(p.boundary_faces.size() == s.triangles.size());
  CHECK(p.contact_faces == 0);
  const BoundaryConformity c = check_boundary(p.mesh, {s}, 1e-6);
  CHECK(c.conforming);
  CHECK(c.boundary_faces == s.triangles.size());
  CHECK(std::abs(c.regions[0].rel_difference) < 1e-9);
  CHECK(point_inside(s, r.region_seeds_lps_mm[0]));
}

TEST_CASE("concave C shape: the seed is inside although the vertex centroid is not; exact voxel volume", "[tetgen]") {
  // 3 x 3 voxels in x-y minus (1,1) and (2,1): a C opening towards +x, 2 voxels deep; 10 mm voxels.
  std::vector<Voxel> vox;
  for (const Voxel& v : box_voxels({0, 0, 0}, {3, 3, 2}))
    if (!(v[1] == 1 && v[0] >= 1)) vox.push_back(v);
  const double s = 10.0;
  const SurfaceMesh c = voxel_surface(vox, s, {0, 0, 0}, "stomach");
  Vec3 centroid{0, 0, 0};
  for (const Vec3& p : c.vertices_lps_mm) centroid = centroid + p;
  centroid = (1.0 / c.vertices_lps_mm.size()) * centroid;
  const std::set<Voxel> filled(vox.begin(), vox.end());
  const auto voxel_of = [&](const Vec3& p) {
    return Voxel{int(std::floor(p[0] / s)), int(std::floor(p[1] / s)), int(std::floor(p[2] / s))};
  };
  REQUIRE_FALSE(filled.count(voxel_of(centroid)));  // the premise: the vertex centroid is outside the organ
  CHECK_FALSE(point_inside(c, centroid));
  const Vec3 seed = interior_point(c);
  CHECK(filled.count(voxel_of(seed)) == 1);  // independent check: the seed lies in a filled voxel
  const TetrahedralizeResult r = tetrahedralize({c}, {});
  CHECK(r.region_seeds_lps_mm[0] == seed);
  const TetMesh& m = r.parts.at(0).mesh;
  check_default_quality(m);
  CHECK(tet_quality_report(m).total_volume_mm3 == Approx(vox.size() * s * s * s).epsilon(1e-9));
  // No tet in the C's opening.
  for (std::size_t t = 0; t < m.tets.size(); ++t) {
    Vec3 g{0, 0, 0};
    for (auto v : m.tets[t]) g = g + m.vertices_lps_mm[v];
    CHECK(filled.count(voxel_of(0.25 * g)) == 1);
  }
  CHECK(check_boundary(m, {c}, 1e-9).conforming);
}

TEST_CASE("two disjoint organs: regions 0 and 1, the gap is not meshed, both volumes match", "[tetgen]") {
  const SurfaceMesh a = icosphere(2, 15.0, {-25, 0, 0}, "left_kidney");
  const SurfaceMesh b = icosphere(2, 12.0, {25, 4, 0}, "right_kidney");
  const TetrahedralizeResult r = tetrahedralize({a, b}, {});
  REQUIRE(r.parts.size() == 1);
  const TetMesh& m = r.parts[0].mesh;
  CHECK(m.organs == std::vector<std::string>{"left_kidney", "right_kidney"});
  check_default_quality(m);
  CHECK(r.tets_per_organ[0] > 0);
  CHECK(r.tets_per_organ[1] > 0);
  CHECK(r.tets_per_organ[0] + r.tets_per_organ[1] == m.tets.size());
  for (std::size_t t = 0; t < m.tets.size(); ++t) {
    Vec3 g{0, 0, 0};
    for (auto v : m.tets[t]) g = g + m.vertices_lps_mm[v];
    g = 0.25 * g;
    const bool in_a = norm(g - Vec3{-25, 0, 0}) < 15.0, in_b = norm(g - Vec3{25, 4, 0}) < 12.0;
    CHECK(in_a != in_b);  // every tet in exactly one sphere: the gap holds none
    CHECK(m.region[t] == (in_a ? 0 : 1));
  }
  const TetQualityReport q = tet_quality_report(m);
  CHECK(q.region_volume_mm3[0] == Approx(enclosed_volume_mm3(a)).epsilon(0.005));
  CHECK(q.region_volume_mm3[1] == Approx(enclosed_volume_mm3(b)).epsilon(0.005));
  const BoundaryConformity c = check_boundary(m, {a, b}, 1e-6);
  CHECK(c.conforming);
  CHECK(c.interface_faces == 0);
  CHECK(c.max_abs_rel_volume_difference < 1e-9);
}

TEST_CASE("two boxes sharing one face: contact faces reported in one conforming mesh", "[tetgen]") {
  // A = 2x2x2 voxels at x in [0,20], B = 3x2x2 voxels at x in [20,50]: the x = 20 face (4 voxel faces, 8 triangles)
  // is given by both organs with identical triangles.
  const SurfaceMesh a = voxel_surface(box_voxels({0, 0, 0}, {2, 2, 2}), 10.0, {0, 0, 0}, "a");
  const SurfaceMesh b = voxel_surface(box_voxels({2, 0, 0}, {5, 2, 2}), 10.0, {0, 0, 0}, "b");
  const TetrahedralizeResult r = tetrahedralize({a, b}, {});
  REQUIRE(r.parts.size() == 1);
  CHECK(r.shared_input_triangles == 8);
  const TetMeshPart& p = r.parts[0];
  CHECK(p.contact_faces == 8);
  for (const TetBoundaryFace& f : p.boundary_faces) {
    if (f.other_organ < 0) continue;
    CHECK(f.organ == 0);
    CHECK(f.other_organ == 1);
    for (auto v : f.vertices) CHECK(p.mesh.vertices_lps_mm[v][0] == 20.0);
  }
  check_default_quality(p.mesh);
  const TetQualityReport q = tet_quality_report(p.mesh);
  CHECK(q.region_volume_mm3[0] == Approx(8000.0).epsilon(1e-9));
  CHECK(q.region_volume_mm3[1] == Approx(12000.0).epsilon(1e-9));
  const BoundaryConformity c = check_boundary(p.mesh, {a, b}, 1e-9);
  CHECK(c.conforming);
  CHECK(c.interface_faces == 8);
  CHECK(c.boundary_faces == a.triangles.size() + b.triangles.size() - 16);

  TetrahedralizeOptions sep;
  sep.multi_organ = MultiOrganMode::SeparateMeshes;
  const TetrahedralizeResult rs = tetrahedralize({a, b}, sep);
  REQUIRE(rs.parts.size() == 2);
  CHECK(rs.runs >= 2);
  for (int o = 0; o < 2; ++o) {
    CHECK(rs.parts[o].contact_faces == 0);
    CHECK(rs.parts[o].mesh.organs == std::vector<std::string>{o == 0 ? "a" : "b"});
    CHECK(tet_quality_report(rs.parts[o].mesh).total_volume_mm3 == Approx(o == 0 ? 8000.0 : 12000.0).epsilon(1e-9));
  }
}

TEST_CASE("target edge becomes a volume bound e^3/(6 sqrt 2) that every tet respects", "[tetgen]") {
  const SurfaceMesh s = icosphere(2, 15.0, {0, 0, 0}, "spleen");
  TetrahedralizeOptions o;
  o.target_edge_mm = 3.0;
  const double bound = 27.0 / (6.0 * std::sqrt(2.0));
  CHECK(tetgen_switches(o) == "pYq1.5/10a" + [&] {
          char b[64];
          std::snprintf(b, sizeof b, "%.9g", bound);
          return std::string(b);
        }() + "AO2z");
  const TetrahedralizeResult fine = tetrahedralize({s}, o);
  const TetrahedralizeResult coarse = tetrahedralize({s}, {});
  CHECK(fine.tet_count > 2 * coarse.tet_count);
  CHECK(fine.volume_bound_mm3 == Approx(bound).epsilon(1e-12));
  {
    // With -Y, TetGen 1.5 leaves tets over the bound near the kept surface (here coarser than the target: its edges
    // are ~4.7 mm); the result counts them and warns. Most tets respect it.
    const TetMesh& m = fine.parts[0].mesh;
    const TetQualityReport q = tet_quality_report(m);
    std::size_t over = 0;
    for (const auto& e : tet_mesh_quality(m)) over += e.volume_mm3 > bound * (1 + 1e-9);
    UNSCOPED_INFO("tets over the bound: " << over << " of " << m.tets.size() << ", max volume " << q.volume_mm3.max);
    CHECK(fine.parts[0].tets_over_volume_bound == over);
    CHECK(q.volume_mm3.p50 <= bound);
    bool warned = false;
    for (const std::string& w : fine.warnings) warned = warned || w.find("exceed the volume bound") != std::string::npos;
    CHECK(warned == (over > 0));
  }
  TetrahedralizeOptions free_boundary = o;
  free_boundary.preserve_boundary = false;
  const TetrahedralizeResult fb = tetrahedralize({s}, free_boundary);
  CHECK(tet_quality_report(fb.parts[0].mesh).volume_mm3.max <= bound * (1 + 1e-9));
  CHECK(fb.parts[0].tets_over_volume_bound == 0);
  CHECK(check_boundary(fb.parts[0].mesh, {s}, 1e-6).conforming);  // Steiner points stay on the input surface
  CHECK(fb.parts[0].boundary_faces.size() > s.triangles.size());   // ... but split its triangles
  o.max_tet_volume_mm3 = 1.0;  // the smaller of the two wins
  CHECK(tetgen_switches(o).find("a1A") != std::string::npos);
  o.preserve_boundary = false;
  o.verbose = true;
  o.optimisation_level = 5;
  CHECK(tetgen_switches(o) == "pq1.5/10a1AO5zV");
  o.min_dihedral_deg = 80;
  CHECK_THROWS_AS(tetgen_switches(o), InvalidInput);
  CHECK_THROWS_AS(tetrahedralize({}, {}), InvalidInput);
}

TEST_CASE("a missed quality target is flagged with the measured numbers", "[tetgen]") {
  const SurfaceMesh s = icosphere(3, 20.0, {0, 0, 0}, "heart");
  TetrahedralizeOptions o;
  o.min_dihedral_deg = 16.0;  // beyond what TetGen's refinement reaches next to a kept icosphere surface
  o.capped_sliver_rounds = 0;  // TetGen alone (the sliver passes reach 16 deg here: tested below)
  o.smooth_slivers = false;
  const TetrahedralizeResult r = tetrahedralize({s}, o);
  const TetQualityReport q = tet_quality_report(r.parts.at(0).mesh);
  INFO("measured min dihedral " << q.min_dihedral_deg.min << ", max radius-edge " << q.radius_edge_ratio.max);
  CHECK(r.parts[0].min_dihedral_deg == q.min_dihedral_deg.min);
  CHECK(r.parts[0].max_radius_edge_ratio == q.radius_edge_ratio.max);
  REQUIRE(q.min_dihedral_deg.min < 16.0);
  CHECK_FALSE(r.quality_target_met);
  REQUIRE(r.warnings.size() == 1);
  CHECK(r.warnings[0].find("quality target missed: min dihedral") != std::string::npos);
  CHECK(r.warnings[0].find("(target 16; ") != std::string::npos);
  CHECK(r.warnings[0].find(" tets below it)") != std::string::npos);
  CHECK(r.runs == 1);
  // The optional improvement pass (optimisation level 10) runs once more and says what it gave.
  o.improve_if_missed = true;
  const TetrahedralizeResult r2 = tetrahedralize({s}, o);
  CHECK(r2.runs == 2);
  bool reported = false;
  for (const std::string& w : r2.warnings) reported = reported || w.find("improvement pass (-pYq1.5/16AO10z)") != std::string::npos;
  CHECK(reported);
  CHECK(r2.parts[0].min_dihedral_deg >= r.parts[0].min_dihedral_deg);
  // The default sliver passes (smoothing the interior, splitting surface edges under flat boundary tets).
  TetrahedralizeOptions with_passes;
  with_passes.min_dihedral_deg = 16.0;
  const TetrahedralizeResult r3 = tetrahedralize({s}, with_passes);
  INFO("with the sliver passes: min dihedral " << r3.parts[0].min_dihedral_deg << " in " << r3.runs << " runs");
  CHECK(r3.parts[0].min_dihedral_deg > r.parts[0].min_dihedral_deg);
  CHECK(r3.quality_target_met == (r3.parts[0].min_dihedral_deg >= 16.0 && r3.parts[0].max_radius_edge_ratio <= 1.5));
  CHECK(check_boundary(r3.parts[0].mesh, {s}, 1e-6).conforming);
}

TEST_CASE("TetGen failures become psm errors that say what is wrong; no TetGen chatter on stdout", "[tetgen]") {
  // One organ made of two overlapping closed cubes: every edge has two triangles, but the surfaces cross.
  SurfaceMesh crossing = voxel_surface({{0, 0, 0}}, 10.0, {0, 0, 0}, "bad_organ");
  const SurfaceMesh other = voxel_surface({{0, 0, 0}}, 10.0, {5.3, 3.1, 2.7}, "x");
  const auto base = static_cast<std::int32_t>(crossing.vertices_lps_mm.size());
  for (const Vec3& p : other.vertices_lps_mm) crossing.vertices_lps_mm.push_back(p);
  for (const auto& t : other.triangles) crossing.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  std::string message;
  const std::string out = capture_fd1([&] {
    try {
      tetrahedralize({crossing}, {});
    } catch (const InvalidInput& e) {
      message = e.what();
    }
  });
  INFO(message);
  CHECK(message.find("self-intersecting") != std::string::npos);
  CHECK(message.find("intersecting input triangles") != std::string::npos);
  CHECK(message.find("(within organ bad_organ near (") != std::string::npos);
  CHECK(out.empty());

  // Two organs whose surfaces cross: the same class, the same explanation.
  const SurfaceMesh s1 = icosphere(2, 10.0, {0, 0, 0}, "o1");
  const SurfaceMesh s2 = icosphere(2, 10.0, {7.3, 1.1, 0.4}, "o2");
  std::string msg2;
  const std::string out2 = capture_fd1([&] {
    try {
      tetrahedralize({s1, s2}, {});
    } catch (const InvalidInput& e) {
      msg2 = e.what();
    }
  });
  CHECK(msg2.find("self-intersecting") != std::string::npos);
  CHECK(msg2.find("(between organs o1 and o2 near (") != std::string::npos);
  CHECK(out2.empty());

  // An open surface is rejected before TetGen, naming the organ and the boundary edges.
  SurfaceMesh open = icosphere(1, 10.0, {0, 0, 0}, "gallbladder");
  open.triangles.pop_back();
  try {
    tetrahedralize({open}, {});
    FAIL("no exception");
  } catch (const InvalidInput& e) {
    const std::string w = e.what();
    CHECK(w.find("gallbladder") != std::string::npos);
    CHECK(w.find("open: 3 boundary edges") != std::string::npos);
  }
  // Inside-out triangles.
  SurfaceMesh flipped = icosphere(1, 10.0, {0, 0, 0}, "inv");
  for (auto& t : flipped.triangles) std::swap(t[1], t[2]);
  CHECK_THROWS_WITH(tetrahedralize({flipped}, {}), Catch::Contains("counter-clockwise seen from outside"));
}

TEST_CASE("verbose forwards TetGen's output to stdout; quiet mode prints nothing on success", "[tetgen]") {
  const SurfaceMesh s = icosphere(1, 10.0, {0, 0, 0}, "o");
  TetrahedralizeOptions o;
  o.verbose = true;
  const std::string loud = capture_fd1([&] { tetrahedralize({s}, o); });
  CHECK(loud.find("tetrahedra") != std::string::npos);
  const std::string quiet = capture_fd1([&] { tetrahedralize({s}, {}); });
  CHECK(quiet.empty());
}

TEST_CASE("benchmark: ~50k-triangle sphere at 1, 3, 5 mm target edge", "[.tetbench]") {
  const QuadSphere qs = make_quad_sphere(65);
  SurfaceMesh s{"sphere", place_sphere(qs, {0, 0, 0}, 40.0), qs.triangles};
  std::cout << "sphere: " << s.triangles.size() << " triangles, radius 40 mm\n";
  for (double e : {5.0, 3.0, 1.0}) {
    TetrahedralizeOptions o;
    o.target_edge_mm = e;
    o.improve_if_missed = e == 5.0;  // once: does optimisation level 10 help?
    const auto t0 = std::chrono::steady_clock::now();
    const TetrahedralizeResult r = tetrahedralize({s}, o);
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const TetMeshPart& p = r.parts[0];
    std::cout << "target edge " << e << " mm: " << r.tet_count << " tets, " << r.vertex_count << " vertices, TetGen "
              << r.tetgen_seconds << " s in " << r.runs << " run(s), total " << total << " s, "
              << r.tet_count / r.tetgen_seconds << " tets/s; min dihedral " << p.min_dihedral_deg
              << " deg, max radius-edge " << p.max_radius_edge_ratio << ", switches " << r.switches << "\n";
  }
}
