// organ_mask (stages/segment/organ_mask.h): the union of an organ's meshes plus the seam between them, and the seam
// limited to the meshes' anchors (static contact vertices), on two spheres of radius 10 mm whose surfaces are 1 mm
// apart along the x axis.
#include <catch2/catch.hpp>
#include <cmath>

#include "pipeline/errors.h"
#include "stages/segment/organ_mask.h"
#include "stages/segment/quad_sphere.h"

using namespace psm;

namespace {

struct TwoSpheres {
  std::vector<SurfaceMesh> meshes;
  std::vector<std::vector<Vec3>> anchors;  //!< per sphere: its vertices within 1.2 mm of the other sphere
  Grid grid;
};

TwoSpheres two_spheres() {
  TwoSpheres t;
  const QuadSphere s = make_quad_sphere(24);
  const std::vector<Vec3> centres{{0, 0, 0}, {21, 0, 0}};
  for (std::size_t m = 0; m < 2; ++m) {
    SurfaceMesh mesh{"liver", place_sphere(s, centres[m], 10.0), s.triangles};
    std::vector<Vec3> a;
    for (const Vec3& p : mesh.vertices_lps_mm)
      if (norm(p - centres[1 - m]) - 10.0 <= 1.2) a.push_back(p);
    t.meshes.push_back(std::move(mesh));
    t.anchors.push_back(std::move(a));
  }
  t.grid.origin_mm = {-12, -12, -12};
  t.grid.spacing_mm = {0.5, 0.5, 0.5};
  t.grid.size = {91, 49, 49};  // x in [-12, 33], y and z in [-12, 12]
  return t;
}

bool inside(const Mask& m, const Vec3& lps) {
  const Vec3 ijk = m.grid.lps_to_index(lps);
  return m.at(std::llround(ijk[0]), std::llround(ijk[1]), std::llround(ijk[2])) != 0;
}

}  // namespace

TEST_CASE("organ mask: the seam fills the contact gap; anchored, not the crease beyond the contact patches",
          "[segment]") {
  const TwoSpheres t = two_spheres();
  // Each sphere's anchors: the vertices of a patch around the axis, within 1.2 mm of the other sphere (16 of them).
  REQUIRE(t.anchors[0].size() >= 3);
  REQUIRE(t.anchors[0].size() == t.anchors[1].size());
  const OrganMaskResult plain = organ_mask(t.meshes, t.grid);
  const OrganMaskResult seam = organ_mask(t.meshes, t.grid, {.seam_gap_mm = 2.0});
  const OrganMaskResult anchored =
      organ_mask(t.meshes, t.grid, {.seam_gap_mm = 2.0, .seam_anchors = t.anchors, .anchor_radius_mm = 0.0});
  // (10.5, 0, 0), the middle of the 1 mm gap on the axis: 0.5 mm from both spheres and their anchors.
  const Vec3 gap{10.5, 0, 0};
  CHECK_FALSE(inside(plain.mask, gap));
  CHECK(inside(seam.mask, gap));
  CHECK(inside(anchored.mask, gap));
  // (10.5, 5, 0), in the crease: sqrt(10.5^2 + 5^2) - 10 = 1.63 mm from both spheres, but 4.07 mm from the nearest
  // anchor of either (measured), beyond the 2 mm seam gap.
  const Vec3 crease{10.5, 5, 0};
  CHECK(inside(seam.mask, crease));
  CHECK_FALSE(inside(anchored.mask, crease));
  CHECK(seam.union_voxels == plain.union_voxels);
  CHECK(anchored.union_voxels == plain.union_voxels);
  CHECK(anchored.seam_voxels > 0);
  CHECK(anchored.seam_voxels < seam.seam_voxels);
  CHECK(anchored.seam_voxels + anchored.unanchored_voxels == seam.seam_voxels);
  CHECK(seam.unanchored_voxels == 0);
  // A wider anchor radius reaches the crease point: 4.07 mm from the anchors, within 2 + 3 mm.
  const OrganMaskResult wide =
      organ_mask(t.meshes, t.grid, {.seam_gap_mm = 2.0, .seam_anchors = t.anchors, .anchor_radius_mm = 3.0});
  CHECK(inside(wide.mask, crease));
  CHECK(wide.seam_voxels > anchored.seam_voxels);
  // Bad anchor input is refused.
  CHECK_THROWS_WITH(organ_mask(t.meshes, t.grid, {.seam_gap_mm = 2.0, .seam_anchors = {t.anchors[0]}}),
                    Catch::Contains("1 anchor lists for 2 meshes"));
  CHECK_THROWS_AS(
      organ_mask(t.meshes, t.grid, {.seam_gap_mm = 2.0, .seam_anchors = t.anchors, .anchor_radius_mm = -1.0}),
      InvalidInput);
}
