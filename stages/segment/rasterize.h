#pragma once
// Segmentation mask from closed meshes (METHOD.md §4: "voxels inside any mesh"), by scanline crossings along the i axis
// in continuous index space: the mesh is mapped to index coordinates of the target grid (any spacing, any orthonormal
// direction), each (j, k) row line is intersected with the triangles, the crossings are sorted and the voxels between
// them filled. Ties (a row line through a vertex or an edge, a voxel centre on a triangle) are broken by simulation of
// simplicity: the row line is taken at (j + e, k + e^2), e -> 0+, and the voxel centre at i + e', so every voxel is
// decided and a surface lying exactly on voxel centres counts the centres on its low side (an index box [a, b]^3 with
// integer corners contains exactly (b - a)^3 voxel centres). Edge tests are evaluated from each edge's lower-numbered
// vertex, so the two triangles of a shared edge always agree (watertight for closed meshes).
#include <cstdint>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/mesh.h"
#include "pipeline/volume.h"

namespace psm {

//! EvenOdd: inside = odd number of crossings before the point (any closed mesh). NonZero: inside = non-zero winding
//! number (sum of +-1 by triangle orientation), which also keeps folded or self-overlapping parts inside.
enum class FillRule { EvenOdd, NonZero };

struct RasterizeOptions {
  //! Label written for mesh m: labels[m] (each 1..255); empty = 1 for every mesh. Where meshes overlap, the
  //! lowest-index mesh containing the voxel wins.
  std::vector<std::uint8_t> labels;
  FillRule fill_rule = FillRule::EvenOdd;
  int threads = 0;  //!< 0 = hardware concurrency; the mask is identical for any value (work split by k slice)
};

//! Mask on `grid` (typically the exam's original grid): voxel centres inside a mesh of `closed_meshes` get its label,
//! the others 0. Meshes should be closed (every edge shared by two triangles); open meshes give unspecified rows but
//! no error. Cost ~ (number of row/triangle crossings) + (filled voxels).
//! \throw psm::InvalidExam for an invalid grid (validate_grid), psm::InvalidInput for a triangle index out of range,
//! a non-finite vertex, or labels of the wrong size or containing 0.
Mask rasterize_meshes(const std::vector<SurfaceMesh>& closed_meshes, const Grid& grid,
                      const RasterizeOptions& options = {});

//! True when `lps` (LPS, mm) lies inside the closed `mesh` by ray parity along +L (x), with the same tie-breaking as
//! rasterize_meshes (ray at (y + e, z + e^2), point at x + e'). O(#triangles). \throw psm::InvalidInput as above.
bool point_inside(const SurfaceMesh& mesh, const Vec3& lps);

//! Signed enclosed volume (mm^3) by the divergence theorem, sum over triangles of dot(a, cross(b, c)) / 6; positive for
//! a closed mesh with outward (counter-clockwise) triangles.
double enclosed_volume_mm3(const SurfaceMesh& mesh);
//! The same for positions and triangles held apart (no copy into a SurfaceMesh); indices are not checked.
double enclosed_volume_mm3(const std::vector<Vec3>& positions, const std::vector<std::array<std::int32_t, 3>>& triangles);

}  // namespace psm
