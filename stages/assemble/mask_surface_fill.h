#pragma once
// The mask fallback's seam fills (mask_surface.h, contact_bridges.h); a light header for the options structs.

namespace psm {

//! The seam fill of the union mask. Dilation: every voxel within seam_gap_mm of two meshes (and, with seam_anchor_mm,
//! near the static vertices of two); Bridges: the contact bridges of contact_bridges.h alone (the gaps between the
//! contact patches); BridgesFirst: for each closing radius the bridges when their closed mask has no handle by its
//! voxels (voxel_genus), else the dilation fill (computed only then).
enum class SeamFill { Dilation, Bridges, BridgesFirst };

}  // namespace psm
