// snap_to_parts (stages/assemble/snap_to_parts.h): the mask surface pulled back onto the partial meshes. Hand-built
// spheres for the pull rules (reach, normal agreement, static faces, step limit, angle bound), the touching-sphere
// fixtures for what it buys the mask-surface path; self-intersection by the CGAL oracle throughout.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <iostream>

#include "pipeline/errors.h"
#include "stages/assemble/assemble.h"
#include "stages/assemble/mask_surface.h"
#include "stages/assemble/snap_to_parts.h"
#include "stages/segment/quad_sphere.h"
#include "stages/segment/rasterize.h"
#include "stages/validate/surface_distance.h"
#include "support/cgal_oracle.h"
#include "support/contact_fixtures.h"

using namespace psm;

namespace {

//! A quad-sphere of `side` cells per face, radius r at c, as a partial mesh without static vertices.
PartialMesh sphere_part(int side, double r, const Vec3& c = {0, 0, 0}) {
  const QuadSphere q = make_quad_sphere(side);
  return {place_sphere(q, c, r), q.triangles, std::vector<std::uint8_t>(q.unit_positions.size(), 0)};
}

SurfaceMesh surface_of(const PartialMesh& p) { return {"s", p.vertices_lps_mm, p.triangles}; }

double smallest_angle(const SurfaceMesh& m) {
  double best = 180.0;
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) {
      const Vec3 a = m.vertices_lps_mm[t[k]], b = m.vertices_lps_mm[t[(k + 1) % 3]],
                 c = m.vertices_lps_mm[t[(k + 2) % 3]];
      const double cs = dot(b - a, c - a) / (norm(b - a) * norm(c - a));
      best = std::min(best, std::acos(std::clamp(cs, -1.0, 1.0)) * 180.0 / M_PI);
    }
  return best;
}

}  // namespace

TEST_CASE("snap: a sphere 1 mm outside a part lands on it, within reach and step", "[assemble]") {
  const PartialMesh part = sphere_part(24, 10.0);
  const SurfaceMesh outer = surface_of(sphere_part(16, 11.0));  // other connectivity, 1 mm out
  SECTION("reach 3 mm, steps of 0.25 mm: every vertex on the part after 4+ iterations") {
    const SnapResult r = snap_to_parts(outer, {part}, {.reach_mm = 3.0, .max_step_mm = 0.25, .iterations = 12});
    CHECK(r.snapped_vertices == static_cast<std::int64_t>(outer.vertices_lps_mm.size()));
    CHECK(r.iterations_done >= 4);
    const SurfaceMesh s{"s", r.positions, outer.triangles};
    // Each vertex lies on the part's polyhedron: between its inscribed sphere and its circumsphere of radius 10.
    for (const Vec3& p : r.positions) {
      CHECK(norm(p) <= 10.0 + 1e-9);
      CHECK(norm(p) >= 9.9);
    }
    CHECK(surface_distance(s, {surface_of(part)}, 0.2).max_mm < 0.1);
    CHECK(std::abs(enclosed_volume_mm3(s) - enclosed_volume_mm3(surface_of(part))) <
          0.01 * enclosed_volume_mm3(surface_of(part)));
    CHECK_FALSE(test::cgal_self_intersects(s.vertices_lps_mm, s.triangles));
    CHECK(r.max_move_mm < 1.5);  // 1 mm along the normal, the rest tangential relaxation
  }
  SECTION("two iterations of 0.25 mm cover half the gap") {
    const SnapResult r = snap_to_parts(outer, {part}, {.reach_mm = 3.0, .max_step_mm = 0.25, .iterations = 2});
    CHECK(r.snapped_vertices == 0);
    for (const Vec3& p : r.positions) CHECK(norm(p) == Approx(10.5).margin(0.06));
  }
  SECTION("out of reach: nothing moves along the normal") {
    const SnapResult r = snap_to_parts(outer, {part}, {.reach_mm = 0.5, .relax = 0.0});
    CHECK(r.positions == outer.vertices_lps_mm);
    CHECK(r.snapped_vertices == 0);
    CHECK(r.iterations_done == 0);
  }
  SECTION("a part facing the other way (inward normals) does not pull") {
    PartialMesh flipped = part;
    for (auto& t : flipped.triangles) std::swap(t[1], t[2]);
    const SnapResult r = snap_to_parts(outer, {flipped}, {.relax = 0.0});
    CHECK(r.positions == outer.vertices_lps_mm);
  }
  SECTION("faces with a static vertex do not pull") {
    PartialMesh half = part;
    for (std::size_t v = 0; v < half.is_static.size(); ++v) half.is_static[v] = half.vertices_lps_mm[v][2] > 0.0;
    const SnapResult r = snap_to_parts(outer, {half}, {.reach_mm = 3.0, .relax = 0.0});
    for (std::size_t v = 0; v < r.positions.size(); ++v) {
      const double z = outer.vertices_lps_mm[v][2];
      if (z > 4.0) CHECK(r.positions[v] == outer.vertices_lps_mm[v]);   // nearest free face beyond reach
      if (z < -4.0) CHECK(norm(r.positions[v]) < 10.0 + 1e-9);           // pulled onto the free half
    }
  }
  SECTION("the result does not depend on the thread count") {
    const SnapResult a = snap_to_parts(outer, {part}, {.threads = 1});
    const SnapResult b = snap_to_parts(outer, {part}, {.threads = 3});
    CHECK(a.positions == b.positions);
    CHECK(a.reverted_by_angle == b.reverted_by_angle);
  }
}

TEST_CASE("snap: moves that would thin a triangle below the angle bound are set back", "[assemble]") {
  // A pancake part (semi-axes 10, 10, 2 mm) inside a sphere of radius 10.5: pulled onto it, the sphere's mid-latitude
  // triangles flatten against the pancake's rim.
  PartialMesh pancake = sphere_part(24, 1.0);
  for (Vec3& p : pancake.vertices_lps_mm) p = Vec3{10.0 * p[0], 10.0 * p[1], 2.0 * p[2]};
  const SurfaceMesh outer = surface_of(sphere_part(8, 10.5));
  const SnapOptions o{.reach_mm = 9.0, .max_step_mm = 0.5, .relax = 0.0, .iterations = 20};
  SnapOptions loose_options = o, tight_options = o;
  loose_options.min_angle_deg = 0.0;
  loose_options.max_fold_deg = 180.0;
  tight_options.min_angle_deg = 25.0;
  const SnapResult loose = snap_to_parts(outer, {pancake}, loose_options);
  const SnapResult tight = snap_to_parts(outer, {pancake}, tight_options);
  const double start = smallest_angle(outer);
  const double loose_angle = smallest_angle({"s", loose.positions, outer.triangles});
  const double tight_angle = smallest_angle({"s", tight.positions, outer.triangles});
  std::cout << "snap onto a pancake: smallest angle " << start << " deg at the start, " << loose_angle
            << " without the bound (" << loose.snapped_vertices << " snapped), " << tight_angle << " with 25 deg ("
            << tight.reverted_by_angle << " set-backs, " << tight.snapped_vertices << " snapped)\n";
  CHECK(loose.reverted_by_angle == 0);
  CHECK(loose.reverted_by_fold == 0);
  // The pancake's rim folds the pulled sphere by up to 90 degrees: a 30-degree fold bound sets moves back.
  SnapOptions fold_options = loose_options;
  fold_options.max_fold_deg = 30.0;
  const SnapResult folded = snap_to_parts(outer, {pancake}, fold_options);
  CHECK(folded.reverted_by_fold > 0);
  CHECK(folded.snapped_vertices < loose.snapped_vertices);
  CHECK_FALSE(test::cgal_self_intersects(folded.positions, outer.triangles));
  CHECK(loose_angle < 25.0);
  CHECK(tight.reverted_by_angle > 0);
  CHECK(tight_angle >= std::min(25.0, start) - 1e-9);
  CHECK(tight.snapped_vertices > 0);
  CHECK(tight.snapped_vertices < loose.snapped_vertices);
  CHECK_FALSE(test::cgal_self_intersects(tight.positions, outer.triangles));
  CHECK_FALSE(test::cgal_self_intersects(loose.positions, outer.triangles));
}

TEST_CASE("snap: the mask surface of touching-sphere fixtures comes back onto the partial meshes", "[assemble]") {
  for (const std::string name : {"two", "four", "eight"}) {
    const test::ContactFixture& f = test::contact_fixture(name);
    const std::vector<PartialMesh> parts = partial_meshes_of(f.deformed, 0);
    std::vector<SurfaceMesh> part_surfaces;
    double sum = 0.0;
    for (const PartialMesh& p : parts) {
      part_surfaces.push_back({"", p.vertices_lps_mm, p.triangles});
      sum += enclosed_volume_mm3(part_surfaces.back());
    }
    const AssembleOptions a{.voxel_mm = f.voxel_mm};
    const MaskSurfaceResult ms =
        surface_from_union_mask(parts, {.voxel_mm = a.mask_voxel_rel * f.voxel_mm,
                                        .seam_gap_mm = a.mask_seam_gap_voxels * f.voxel_mm,
                                        .closing_mm = a.mask_closing_voxels * f.voxel_mm,
                                        .facet_size_rel = 1.0 / a.mask_voxel_rel,
                                        .facet_distance_rel = 0.25 / a.mask_voxel_rel});
    const SnapResult r = snap_to_parts(ms.surface, parts,
                                       {.reach_mm = 3.0 * f.voxel_mm, .max_step_mm = 0.25 * f.voxel_mm});
    const SurfaceMesh snapped{"s", r.positions, ms.surface.triangles};
    const double v0 = enclosed_volume_mm3(ms.surface), v1 = enclosed_volume_mm3(snapped);
    const SurfaceDistance d0 = surface_distance(ms.surface, part_surfaces, 0.5 * f.voxel_mm);
    const SurfaceDistance d1 = surface_distance(snapped, part_surfaces, 0.5 * f.voxel_mm);
    std::cout << "snap " << name << ": volume " << 100 * (v0 / sum - 1) << " % -> " << 100 * (v1 / sum - 1)
              << " % over the partial meshes, distance to them mean " << d0.mean_mm << " -> " << d1.mean_mm
              << " mm, max " << d0.max_mm << " -> " << d1.max_mm << " mm; " << r.snapped_vertices << " of "
              << r.positions.size() << " vertices snapped, " << r.reverted_by_angle << " / " << r.reverted_by_guard
              << " set back (angle / guard), smallest angle " << smallest_angle(ms.surface) << " -> "
              << smallest_angle(snapped) << " deg\n";
    CHECK_FALSE(test::cgal_self_intersects(snapped.vertices_lps_mm, snapped.triangles));
    CHECK(smallest_angle(snapped) >= 10.0 - 1e-9);
    CHECK(r.snapped_vertices > static_cast<std::int64_t>(r.positions.size() / 2));
    CHECK(v1 < v0);
    CHECK(v1 > sum);  // the gaps stay filled
    CHECK(d1.mean_mm < 0.5 * d0.mean_mm);
    CHECK(d1.max_mm <= d0.max_mm + 1e-9);
  }
}

TEST_CASE("snap: bad input is named", "[assemble]") {
  const PartialMesh part = sphere_part(4, 10.0);
  const SurfaceMesh s = surface_of(sphere_part(4, 11.0));
  CHECK_THROWS_AS(snap_to_parts(s, {part}, {.reach_mm = 0.0}), InvalidInput);
  CHECK_THROWS_AS(snap_to_parts(s, {part}, {.max_step_mm = -1.0}), InvalidInput);
  CHECK_THROWS_AS(snap_to_parts(s, {part}, {.min_angle_deg = 60.0}), InvalidInput);
  CHECK_THROWS_AS(snap_to_parts(s, {part}, {.iterations = -1}), InvalidInput);
  CHECK_THROWS_AS(snap_to_parts(s, {part}, {.max_fold_deg = 0.0}), InvalidInput);
  CHECK_THROWS_AS(snap_to_parts({"e", {}, {}}, {part}), InvalidInput);
  PartialMesh all_static = part;
  std::fill(all_static.is_static.begin(), all_static.is_static.end(), 1);
  CHECK_THROWS_WITH(snap_to_parts(s, {all_static}), Catch::Contains("no free face"));
}
