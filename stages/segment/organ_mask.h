#pragma once
// An organ's voxel mask from its deformed meshes (METHOD.md §4, "voxels inside any mesh"), plus the thin seams between
// them. Meshes of one organ stop where they meet (their static vertices hold them a fraction of a voxel to about a
// voxel apart), so the plain union misses the gap voxels along every contact; until the assemble stage stitches the
// meshes into one surface, organ_mask fills the voxels that lie within seam_gap_mm of two different meshes of the
// organ (the intersection of the two meshes' dilations, outside both), which is exactly such a gap.
#include <vector>

#include "pipeline/mesh.h"
#include "pipeline/volume.h"

namespace psm {

struct OrganMaskOptions {
  double seam_gap_mm = 0.0;  //!< fill gaps up to this wide between two meshes; 0 = plain union
  //! Closed meshes of other organs: seam voxels inside them are not filled (organs never share a voxel).
  const std::vector<SurfaceMesh>* exclude = nullptr;
  int threads = 0;           //!< 0 = all cores; the mask does not depend on it
  //! When non-empty (one list per mesh, LPS mm; e.g. the static contact vertices of each mesh): a seam voxel must
  //! also lie within seam_gap_mm + anchor_radius_mm of the anchors of two different meshes, so the seam fills the gap
  //! between their contact patches and not the open creases beyond the patches' rims.
  std::vector<std::vector<Vec3>> seam_anchors;
  double anchor_radius_mm = 0.0;
};

struct OrganMaskResult {
  Mask mask;                        //!< on the requested grid, 1 inside
  std::int64_t union_voxels = 0;    //!< inside some mesh
  std::int64_t seam_voxels = 0;     //!< added between meshes
  std::int64_t unanchored_voxels = 0;  //!< with seam_anchors: seam candidates left out, away from the anchors
};

//! \throw as rasterize_meshes (psm::InvalidExam for a bad grid, psm::InvalidInput for bad meshes or options).
OrganMaskResult organ_mask(const std::vector<SurfaceMesh>& closed_meshes, const Grid& grid,
                           const OrganMaskOptions& options = {});

}  // namespace psm
