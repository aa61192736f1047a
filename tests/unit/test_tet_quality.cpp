// Tet quality module (stages/validate/tet_quality.h) on hand-computed tets and small hand-built meshes.
#include <catch2/catch.hpp>
#include <cmath>
#include <nlohmann/json.hpp>

#include "pipeline/errors.h"
#include "stages/segment/rasterize.h"  // enclosed_volume_mm3
#include "stages/validate/tet_quality.h"

using namespace psm;

namespace {

const double kRegularDihedral = std::acos(1.0 / 3.0) * 180.0 / M_PI;  // 70.5288 deg

// Regular tet with edge 2 sqrt(2), positively oriented (a, b, d, c of the alternate cube corners).
const Vec3 kA{1, 1, 1}, kB{1, -1, -1}, kC{-1, -1, 1}, kD{-1, 1, -1};

//! Unit cube [0,1]^3 * s shifted by `o`, as 6 Kuhn tets around the diagonal (0,0,0)-(1,1,1), region r.
void add_cube(TetMesh& m, const Vec3& o, double s, std::int32_t r) {
  const auto base = static_cast<std::int32_t>(m.vertices_lps_mm.size());
  for (int i = 0; i < 8; ++i)
    m.vertices_lps_mm.push_back(o + s * Vec3{double(i & 1), double((i >> 1) & 1), double((i >> 2) & 1)});
  // Paths 0 -> 7 through the cube corners (bit flips in each order).
  const int orders[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (const auto& ord : orders) {
    std::array<std::int32_t, 4> t{};
    int v = 0;
    t[0] = base;
    for (int k = 0; k < 3; ++k) {
      v |= 1 << ord[k];
      t[k + 1] = base + v;
    }
    const auto& X = m.vertices_lps_mm;
    if (dot(cross(X[t[1]] - X[t[0]], X[t[2]] - X[t[0]]), X[t[3]] - X[t[0]]) < 0) std::swap(t[2], t[3]);
    m.tets.push_back(t);
    m.region.push_back(r);
  }
}

}  // namespace

TEST_CASE("regular tet: dihedral acos(1/3), radius ratio 1, aspect 1, scaled Jacobian 1", "[tetquality]") {
  const TetElementQuality q = tet_element_quality(kA, kB, kC, kD);
  const double e = 2 * std::sqrt(2.0);
  CHECK(q.volume_mm3 == Approx(e * e * e / (6 * std::sqrt(2.0))));  // 8/3
  CHECK(q.min_dihedral_deg == Approx(kRegularDihedral).epsilon(1e-12));
  CHECK(q.max_dihedral_deg == Approx(kRegularDihedral).epsilon(1e-12));
  CHECK(kRegularDihedral == Approx(70.5288).margin(1e-4));
  CHECK(q.radius_edge_ratio == Approx(std::sqrt(6.0) / 4).epsilon(1e-12));
  CHECK(q.radius_ratio == Approx(1.0).epsilon(1e-12));
  CHECK(q.aspect_ratio == Approx(1.0).epsilon(1e-12));
  CHECK(q.scaled_jacobian == Approx(1.0).epsilon(1e-12));
  CHECK_FALSE(q.inverted);
  CHECK_FALSE(q.zero_volume);
}

TEST_CASE("corner tet of the unit cube: hand-computed measures", "[tetquality]") {
  // (0,0,0),(1,0,0),(0,1,0),(0,0,1): V = 1/6; dihedrals 90 deg on the axis edges, acos(1/sqrt 3) on the others;
  // R = sqrt(3)/2, l_min = 1; r = 3V / (3/2 + sqrt(3)/2); scaled Jacobian min at a non-right corner: sqrt2 / (1*sqrt2*sqrt2).
  const TetElementQuality q = tet_element_quality({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1});
  const double r = 0.5 / (1.5 + std::sqrt(3.0) / 2);
  CHECK(q.volume_mm3 == Approx(1.0 / 6));
  CHECK(q.max_dihedral_deg == Approx(90.0));
  CHECK(q.min_dihedral_deg == Approx(std::acos(1 / std::sqrt(3.0)) * 180 / M_PI));
  CHECK(q.radius_edge_ratio == Approx(std::sqrt(3.0) / 2));
  CHECK(q.radius_ratio == Approx(3 * r / (std::sqrt(3.0) / 2)));
  CHECK(q.radius_ratio == Approx(std::sqrt(3.0) - 1));  // closed form of the line above
  CHECK(q.aspect_ratio == Approx(std::sqrt(2.0) / (2 * std::sqrt(6.0) * r)));
  CHECK(q.scaled_jacobian == Approx(std::sqrt(2.0) / 2));
}

TEST_CASE("flat sliver and repeated vertex are zero-volume, inverted tet is inverted", "[tetquality]") {
  // Four corners of a square (coplanar): zero volume; the diagonal edges carry 0 and 180 deg dihedrals.
  const TetElementQuality flat = tet_element_quality({0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0});
  CHECK(flat.zero_volume);
  CHECK_FALSE(flat.inverted);
  CHECK(flat.min_dihedral_deg == Approx(0.0).margin(1e-9));
  CHECK(flat.max_dihedral_deg == Approx(180.0).margin(1e-9));
  CHECK(flat.radius_ratio == 0.0);
  CHECK(std::isinf(flat.radius_edge_ratio));
  // A nearly flat sliver (height 1e-3 over the square): tiny but positive, radius ratio close to 0.
  const TetElementQuality sliver = tet_element_quality({0, 0, 0}, {1, 0, 0}, {0, 1, 0.001}, {1, 1, 0});
  const TetElementQuality sliver_pos =
      sliver.volume_mm3 > 0 ? sliver : tet_element_quality({0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0.001});
  CHECK_FALSE(sliver_pos.zero_volume);
  CHECK(std::abs(sliver_pos.volume_mm3) == Approx(0.001 / 6).epsilon(1e-6));
  CHECK(sliver_pos.radius_ratio < 0.01);
  CHECK(sliver_pos.min_dihedral_deg < 0.2);
  CHECK(sliver_pos.max_dihedral_deg > 179.8);
  CHECK(tet_element_quality({0, 0, 0}, {1, 0, 0}, {1, 0, 0}, {0, 0, 1}).zero_volume);
  // Swapping two corners of the regular tet inverts it; all angle measures stay, volume and Jacobian change sign.
  const TetElementQuality inv = tet_element_quality(kA, kB, kD, kC);
  CHECK(inv.inverted);
  CHECK(inv.volume_mm3 == Approx(-8.0 / 3));
  CHECK(inv.scaled_jacobian == Approx(-1.0));
  CHECK(inv.min_dihedral_deg == Approx(kRegularDihedral));
}

TEST_CASE("report counts inverted and zero-volume tets, sums volumes per region, finds the worst", "[tetquality]") {
  TetMesh m;
  m.vertices_lps_mm = {kA, kB, kC, kD, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  m.tets = {{0, 1, 2, 3}, {0, 1, 3, 2}, {4, 5, 6, 7}};
  m.region = {0, 1, 1};
  m.organs = {"liver", "kidney"};
  const TetQualityReport r = tet_quality_report(m);
  CHECK(r.tet_count == 3);
  CHECK(r.inverted_count == 1);
  CHECK(r.zero_volume_count == 1);
  CHECK(r.total_volume_mm3 == Approx(0.0).margin(1e-12));
  REQUIRE(r.region_volume_mm3.size() == 2);
  CHECK(r.region_volume_mm3[0] == Approx(8.0 / 3));
  CHECK(r.region_volume_mm3[1] == Approx(-8.0 / 3));
  CHECK(r.worst_min_dihedral.tet == 2);
  CHECK(r.worst_min_dihedral.centroid_lps_mm[0] == Approx(0.5));
  CHECK(r.worst_scaled_jacobian.tet == 1);
  CHECK(r.radius_edge_ratio.non_finite == 1);
  // 12 regular dihedrals in the 70-80 bin, the flat tet's 0 and 180 (end bin) and its 90-degree ones.
  std::size_t total = 0;
  for (auto c : r.dihedral_deg.counts) total += c;
  CHECK(total == 18);
  CHECK(r.dihedral_deg.counts.size() == 18);
  CHECK(r.dihedral_deg.counts[7] == 12);
  CHECK(r.dihedral_deg.counts[0] >= 1);
  CHECK(r.dihedral_deg.counts[17] >= 1);
  const nlohmann::json j = to_json(r);
  CHECK(j["inverted_count"] == 1);
  CHECK(j["min_dihedral_deg"]["max"].get<double>() == Approx(kRegularDihedral));
  m.tets[0][0] = 99;
  CHECK_THROWS_AS(tet_quality_report(m), InvalidInput);
}

TEST_CASE("boundary faces of two adjacent Kuhn cubes: 20 outer + 2 contact triangles; conformity check", "[tetquality]") {
  TetMesh m;
  add_cube(m, {0, 0, 0}, 10, 0);
  add_cube(m, {10, 0, 0}, 10, 1);
  // Merge the second cube's x = 10 face vertices with the first cube's x = 10 vertices.
  std::vector<std::int32_t> remap(16);
  for (int i = 0; i < 16; ++i) remap[i] = i;
  for (int i = 8; i < 16; ++i)
    for (int j = 0; j < 8; ++j)
      if (m.vertices_lps_mm[i] == m.vertices_lps_mm[j]) remap[i] = j;
  for (auto& t : m.tets)
    for (auto& v : t) v = remap[v];
  m.organs = {"a", "b"};
  const auto faces = tet_boundary_faces(m);
  std::size_t outer = 0, contact = 0;
  for (const auto& f : faces) {
    (f.other_organ < 0 ? outer : contact)++;
    // Outward orientation: the face normal points away from its tet's centroid side, i.e. away from the cube centre.
    const auto& X = m.vertices_lps_mm;
    const Vec3 n = cross(X[f.vertices[1]] - X[f.vertices[0]], X[f.vertices[2]] - X[f.vertices[0]]);
    const Vec3 centre = f.organ == 0 ? Vec3{5, 5, 5} : Vec3{15, 5, 5};
    CHECK(dot(n, X[f.vertices[0]] - centre) > 0);
  }
  CHECK(outer == 20);  // each cube: 5 outer faces x 2 triangles (the Kuhn split halves every face)
  CHECK(contact == 2);
  // Input surfaces = each organ's faces (outer + contact) of the unperturbed mesh: conforming, volumes 1000 each.
  std::vector<SurfaceMesh> surfaces(2);
  for (int o = 0; o < 2; ++o) {
    surfaces[o].organ = m.organs[o];
    surfaces[o].vertices_lps_mm = m.vertices_lps_mm;
    for (const auto& f : faces) {
      if (f.organ == o) surfaces[o].triangles.push_back(f.vertices);
      if (f.other_organ == o) surfaces[o].triangles.push_back({f.vertices[0], f.vertices[2], f.vertices[1]});
    }
  }
  CHECK(enclosed_volume_mm3(surfaces[0]) == Approx(1000.0));
  const BoundaryConformity ok = check_boundary(m, surfaces, 1e-9);
  CHECK(ok.conforming);
  CHECK(ok.boundary_faces == 20);
  CHECK(ok.interface_faces == 2);
  CHECK(ok.max_abs_rel_volume_difference < 1e-12);
  // Move the corner (0,0,0) outwards by 0.5 mm: the faces around it leave the surface, region 0 gains volume.
  TetMesh moved = m;
  moved.vertices_lps_mm[0] = {-0.5, 0, 0};
  const BoundaryConformity bad = check_boundary(moved, surfaces, 0.01);
  CHECK_FALSE(bad.conforming);
  CHECK(bad.faces_off_surface >= 2);
  CHECK(bad.max_distance_mm == Approx(0.5).margin(1e-9));
  CHECK(bad.regions[0].rel_difference > 0);
  CHECK(bad.regions[1].rel_difference == Approx(0.0).margin(1e-12));
  CHECK_THROWS_AS(check_boundary(m, {surfaces[0]}, 0.1), InvalidInput);  // region "b" has no surface
}
