#pragma once
// The mask fallback's seam fill by contact bridges. Static vertices freeze a little short of the mesh they met, so the
// union mask of an organ's partial meshes has a gap along every contact. The dilation seam fill (organ_mask.h) fills
// every voxel within a seam width of two meshes: on a coarse grid that is far more than the gap (the CT kidney's 3
// voxels are 9 mm, and its surface came out 27 % above the partial meshes plus their contact gap). A bridge fills the
// gap itself: for each face of a partial mesh whose three vertices are static, the prism between the face and its
// vertices' closest points on the organ's other meshes, lengthened by half a voxel at both ends so that thin gaps
// still hold voxel centres. Their union is the contact gap of contact_gap.h, which is what any single surface of the
// organ has to add to the partial meshes.
#include <cstdint>
#include <vector>

#include "pipeline/volume.h"
#include "stages/assemble/assemble_options.h"

namespace psm {

struct ContactBridgeOptions {
  //! Faces with a vertex farther than this (mm) from the other meshes get no bridge (a static vertex frozen far from
  //! any other mesh has no contact to bridge). > 0.
  double max_length_mm = 3.0;
};

struct ContactBridgeResult {
  std::int64_t bridged_faces = 0;  //!< faces whose prism was filled
  std::int64_t too_long = 0;       //!< static faces left out for max_length_mm
  std::int64_t added_voxels = 0;   //!< voxels set that were 0
};

//! Sets the voxels of `mask` whose centres lie in a bridge of `meshes` (the partial meshes of one organ, their static
//! flags marking the contacts). \throw psm::InvalidInput on bad options or meshes (as closest_on_other_meshes).
ContactBridgeResult add_contact_bridges(Mask& mask, const std::vector<PartialMesh>& meshes,
                                        const ContactBridgeOptions& options);

}  // namespace psm
