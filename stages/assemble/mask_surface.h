#pragma once
// The last fallback of the assemble stage: one surface reconstructed from the organ's union mask. The partial meshes
// are rasterised on a fine axis-aligned grid with the seams between them filled (organ_mask), the mask is blurred a
// little and its 0.5 level is meshed by CGAL's Delaunay surface mesher (Mesh_3 on the implicit function, manifold
// option), which guarantees a closed 2-manifold, intersection-free surface whatever the contact configuration. It
// gives up the partial meshes' vertices and quad-sphere structure, so it runs only when stitching and the union fail.
#include <vector>

#include "pipeline/mesh.h"
#include "pipeline/volume.h"
#include "stages/assemble/assemble_options.h"

namespace psm {

struct MaskSurfaceOptions {
  double voxel_mm = 1.0;            //!< spacing of the rasterisation grid (> 0)
  double seam_gap_mm = 2.0;         //!< gaps up to this wide between two partial meshes are filled
  double closing_mm = 1.0;          //!< morphological closing radius (removes thin tunnels); cavities are always filled
  double blur_sigma_voxels = 0.7;   //!< Gaussian blur of the mask before the 0.5 level is meshed; 0 = none
  double facet_size_rel = 1.0;      //!< Delaunay ball radius bound, relative to voxel_mm
  double facet_distance_rel = 0.2;  //!< surface approximation bound, relative to voxel_mm
  double facet_angle_deg = 25.0;    //!< minimum facet angle the mesher aims for (CGAL needs <= 30 to terminate)
};

struct MaskSurfaceResult {
  SurfaceMesh surface;           //!< closed, outward; the largest component
  std::int64_t mask_voxels = 0;  //!< inside the union (seams included)
  std::int64_t components_dropped = 0;
};

//! \throw psm::InvalidInput (no meshes, bad options), psm::TopologyError when the mask is empty or the mesher
//! yields no closed surface.
MaskSurfaceResult surface_from_union_mask(const std::vector<PartialMesh>& meshes, const MaskSurfaceOptions& options);

//! The same meshing of a binary mask on its own grid (e.g. a reference segmentation on an exam's grid, anisotropic or
//! oblique): closing by options.closing_mm, cavities filled, blurred by blur_sigma_voxels along each axis, facets
//! relative to the smallest spacing (voxel_mm and seam_gap_mm are not used). A mask touching the grid border is closed
//! flat there (outside the grid counts as outside).
//! \throw psm::InvalidInput (bad options), psm::TopologyError (empty mask, no surface).
MaskSurfaceResult surface_of_mask(Mask mask, const MaskSurfaceOptions& options);

}  // namespace psm
