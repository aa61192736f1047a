#pragma once
// The last fallback of the assemble stage: one surface reconstructed from the organ's union mask. The partial meshes
// are rasterised on a fine axis-aligned grid with the seams between them filled (organ_mask), the mask is blurred a
// little and its 0.5 level is meshed by CGAL's Delaunay surface mesher (Mesh_3 on the implicit function, manifold
// option), which guarantees a closed 2-manifold, intersection-free surface whatever the contact configuration. It
// gives up the partial meshes' vertices and quad-sphere structure, so it runs only when stitching and the union fail.
#include <memory>
#include <utility>
#include <vector>

#include "pipeline/mesh.h"
#include "pipeline/volume.h"
#include "stages/assemble/assemble_options.h"
#include "stages/assemble/voxel_topology.h"  // voxel_genus

namespace psm {

struct MaskSurfaceOptions {
  double voxel_mm = 1.0;            //!< spacing of the rasterisation grid (> 0)
  //! surface_from_union_mask: the grid holds at most this many voxels; when the meshes' box at voxel_mm needs more,
  //! the spacing grows until it fits (MaskSurfaceResult::grid_voxel_mm). 0 = no limit.
  std::int64_t max_grid_voxels = 0;
  double seam_gap_mm = 2.0;         //!< gaps up to this wide between two partial meshes are filled
  //! surface_from_union_mask: >= 0: the seam fill is limited to within seam_gap_mm + this of the static vertices of
  //! two meshes (OrganMaskOptions::seam_anchors): the gap between contact patches, not the open creases beyond
  //! their rims. < 0: the seam fill acts wherever two meshes are within seam_gap_mm.
  double seam_anchor_mm = -1.0;
  //! surface_from_union_mask: how the seams between the meshes are filled (SeamFill).
  SeamFill seam_fill = SeamFill::Dilation;
  double bridge_length_mm = 3.0;    //!< Bridges / BridgesFirst: longest contact bridge (contact_bridges.h), > 0
  double closing_mm = 1.0;          //!< morphological closing radius (removes thin tunnels); cavities are always filled
  //! surface_from_union_mask: >= 0: the closing's fill is thinned back to the union mask (thin_closing_fill: only
  //! the sheets that close tunnels stay, grown by this many voxels), and the whole closing is taken only when that
  //! keeps more handles by the screen. < 0: the whole closing (which also fills every concavity narrower than its
  //! ball). surface_of_mask does not thin.
  int thin_grow_voxels = -1;
  double blur_sigma_voxels = 0.7;   //!< Gaussian blur of the mask before the 0.5 level is meshed; 0 = none
  double facet_size_rel = 1.0;      //!< Delaunay ball radius bound, relative to voxel_mm
  double facet_distance_rel = 0.2;  //!< surface approximation bound, relative to voxel_mm
  double facet_angle_deg = 25.0;    //!< minimum facet angle the mesher aims for (CGAL needs <= 30 to terminate)
  //! surface_from_union_mask: closing radii (mm) to try in this order instead of closing_mm alone; the union is
  //! rasterised and its dilation distance computed once for all of them. Ascending with skip_if_handles.
  std::vector<double> closing_candidates_mm;
  //! surface_from_union_mask: the grid's margin allows for at least this closing (mm), so that calls with fewer
  //! candidates land on the grid (and the union-mask cache entry) of a call with the whole ladder.
  double grid_closing_mm = 0.0;
  //! Skip the (expensive) meshing of a closing whose blurred mask already has handles by its voxels (voxel_genus of
  //! the voxels at or above the 0.5 level, closed cubes) and go on to the next candidate: each seam fill climbs the
  //! closings until its field has no handle, and of those fields the one with the fewest voxels at the level is
  //! meshed (a fill stops climbing once it holds as many as the best found). Without it the first candidate is
  //! meshed. When every candidate is skipped the result has no surface (and the last candidate's prescreen_genus > 0).
  bool skip_if_handles = false;
};

//! One closed field that surface_from_union_mask computed: its closing, seam fill, screen and size.
struct MaskCandidate {
  double closing_mm = 0.0;
  SeamFill fill = SeamFill::Dilation;  //!< Dilation or Bridges
  std::int64_t voxel_genus = -1;       //!< the screen (voxel_genus of the level's voxels)
  std::int64_t level_voxels = 0;       //!< voxels at or above the 0.5 level of the blurred field
  bool thinned = false;                //!< the closing's fill thinned to what the topology needs
  bool meshed = false;                 //!< the field the surface was meshed from
};

struct MaskSurfaceResult {
  SurfaceMesh surface;           //!< closed, outward; the largest component
  std::int64_t mask_voxels = 0;  //!< inside the union (seams included)
  double grid_voxel_mm = 0.0;    //!< surface_from_union_mask: the grid's spacing (voxel_mm unless max_grid_voxels)
  std::int64_t grid_voxels = 0;  //!< the grid's voxel count
  std::int64_t components_dropped = 0;
  SeamFill seam_fill = SeamFill::Dilation;  //!< the fill of the surface (Dilation or Bridges)
  std::int64_t prescreen_genus = -1;  //!< voxel_genus of the closed, blurred mask at the 0.5 level (-1: not computed)
  double closing_mm = 0.0;            //!< the closing radius of the surface (or of the last candidate screened)
  bool thinned = false;               //!< the surface's closing was thinned (thin_grow_voxels)
  //! skip_if_handles: the candidates skipped, (closing radius mm, voxel genus) in order.
  std::vector<std::pair<double, std::int64_t>> screened_out;
  std::int64_t level_voxels = 0;  //!< the meshed field's voxels at or above its 0.5 level (grid voxels)
  //! Every closed field computed, in order; the meshed one is flagged (with skip_if_handles and a handle-free field:
  //! the handle-free one with the fewest level_voxels).
  std::vector<MaskCandidate> candidates;
};

//! The union mask of one set of partial meshes and its dilations (DilationLevels), kept between surface_from_union_mask
//! calls that land on the same grid with the same seam fill (the assemble stage tries several closings in turn). One
//! cache serves one set of meshes: the caller must not pass it with other meshes.
struct UnionMaskCache {
  struct Entry;
  struct Scratch;
  std::vector<std::shared_ptr<const Entry>> entries;  //!< the unions computed on the last grid, one per seam fill
  int reuses = 0;                      //!< calls that took it instead of computing it again
  //! Working memory of the closings, kept between calls: fresh grids per closing would be paged in anew each time.
  std::shared_ptr<Scratch> scratch;
};

//! \throw psm::InvalidInput (no meshes, bad options, a max_grid_voxels that no spacing meets), psm::TopologyError
//! when the mask is empty or the mesher yields no closed surface. With `cache`, the union mask and its dilations come
//! from it when its grid and seam fill match (the same surface as without), and are stored in it otherwise.
MaskSurfaceResult surface_from_union_mask(const std::vector<PartialMesh>& meshes, const MaskSurfaceOptions& options,
                                          UnionMaskCache* cache = nullptr);

//! The same meshing of a binary mask on its own grid (e.g. a reference segmentation on an exam's grid, anisotropic or
//! oblique): closing by options.closing_mm, cavities filled, blurred by blur_sigma_voxels along each axis (the
//! cavities the blur seals filled too), facets
//! relative to the smallest spacing (voxel_mm and seam_gap_mm are not used). A mask touching the grid border is closed
//! flat there (outside the grid counts as outside).
//! \throw psm::InvalidInput (bad options), psm::TopologyError (empty mask, no surface).
MaskSurfaceResult surface_of_mask(Mask mask, const MaskSurfaceOptions& options);

}  // namespace psm
