#pragma once
// The assemble stage core (METHOD.md §4): one organ's partial closed meshes (quad-spheres deformed by the segment
// stage, with static contact vertices) become ONE closed, 2-manifold, outward, genus-0 surface free of
// self-intersection. Paths, tried in order until the result validates (mesh_checks.h):
//   Single         one mesh without static vertices: returned as is;
//   Stitch         static vertices removed (remove_static), facing boundary loops paired (pair_loops) and zipped
//                  (zip_loops), seam relaxed (smooth_seam);
//   Union          dilated contact zones united by CGAL corefinement, seam band remeshed (union_fallback);
//   UnionWide      the same with three times the margin plus half, then one, mean edge length (closes tunnels a
//                  narrow margin can leave along lines where 4+ meshes meet);
//   MaskSurface    the surface of the union mask, meshed by CGAL's Delaunay surface mesher (mask_surface.h).
// Every failed path leaves its reason in the result; when all fail, psm::TopologyError carries all reasons.
#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/mesh.h"
#include "stages/assemble/assemble_options.h"
#include "stages/assemble/contact_gap.h"
#include "stages/assemble/mesh_checks.h"
#include "stages/segment/deform.h"

namespace psm {

enum class AssemblePath { Single, Stitch, Union, UnionWide, MaskSurface };
const char* assemble_path_name(AssemblePath path);

struct AssembleResult {
  SurfaceMesh surface;
  AssemblePath path = AssemblePath::Single;
  std::string fallback_reason;           //!< why the paths before `path` failed ("" for Single / Stitch)
  std::int64_t static_vertices = 0;      //!< static flags over all meshes
  std::int64_t removed_vertices = 0;     //!< stitch: vertices dropped (static + clean-up)
  std::int64_t cleanup_faces = 0;        //!< stitch: faces removed by the manifold clean-up
  std::int64_t loops = 0;                //!< stitch: boundary loops found
  std::int64_t seams = 0;                //!< stitch: loop pairs and junction arc pairs zipped
  std::int64_t junction_holes = 0;       //!< stitch: holes filled where the bands of a junction meet
  std::int64_t stitched_triangles = 0;   //!< stitch: band and hole-fill triangles
  std::vector<std::int32_t> seam_vertices;  //!< into surface: stitch: loop vertices; union: corefinement vertices
  double mask_closing_voxels = 0.0;      //!< mask-surface: the closing radius that gave a valid surface
  std::string mask_seam_fill;            //!< mask-surface: the seam fill of that surface ("dilation", "bridges")
  bool mask_closing_thinned = false;     //!< mask-surface: the closing thinned to the sheets that close tunnels
  double mask_grid_voxel_mm = 0.0;       //!< mask-surface: the union mask's grid spacing (assemble.mask_max_mvoxels)
  std::int64_t mask_grid_voxels = 0;     //!< mask-surface: its voxel count
  //! mask-surface: every closed field the mask surface's calls computed, in order (closing in work voxels, fill,
  //! voxel genus, volume of the level's voxels in mL, whether it was thinned, whether it was meshed); a later call can
  //! list a closing again
  struct MaskCandidateReport {
    double closing_voxels = 0.0;
    std::string fill;
    std::int64_t voxel_genus = -1;
    double volume_ml = 0.0;
    bool thinned = false;  //!< the closing's fill thinned to the sheets that close tunnels
    bool meshed = false;
  };
  std::vector<MaskCandidateReport> mask_candidates;
  std::int64_t snapped_vertices = 0;     //!< mask-surface: vertices pulled onto a partial mesh (snap_to_parts)
  double snap_max_move_mm = 0.0;         //!< mask-surface: largest pull
  std::int64_t untangled_pairs = 0;      //!< stitch: crossing face pairs of the zipped surface before untangling
  double untangle_max_move_mm = 0.0;     //!< stitch: largest untangling move
  //! stitch: crossing pairs untangling left; the zipped surface then bounds a solid only by its winding number and is
  //! meshed again through its mask (stitch_resurfaced) whatever its angles
  std::int64_t stitch_tangled_pairs = 0;
  bool stitch_resurfaced = false;        //!< stitch: meshed again through its own mask (stitch_resurface_below_deg)
  double stitch_resurface_closing_voxels = 0.0;  //!< stitch: the closing of that mask (work voxels)
  //! stitch: smallest angle of the zipped, relaxed surface (not relaxed when tangled: stitch_tangled_pairs)
  double stitch_zipped_min_angle_deg = 0.0;
  int smoothing_iterations = 0;          //!< stitch: seam relaxation iterations kept
  double smoothing_max_move_mm = 0.0;
  DihedralStats dihedral;                //!< seam vs rest, on the final surface
  double volume_mm3 = 0.0;               //!< enclosed by the surface
  double partial_volume_sum_mm3 = 0.0;   //!< sum of the partial meshes' volumes (they do not overlap)
  ContactGap contact_gap;                //!< between the partial meshes: what any single surface adds to their sum
  double wall_s = 0.0;
};

//! Assembles one organ's partial meshes (each closed, CCW outward, with #V static flags; static vertices are those
//! facing another mesh of the SAME organ). `organ` names the result. \throw psm::InvalidInput (no meshes, bad sizes),
//! psm::TopologyError when every path fails (message lists each path's reason).
AssembleResult assemble_organ(const std::vector<PartialMesh>& meshes, const std::string& organ,
                              const AssembleOptions& options = {});

//! The partial meshes of `organ` from a deformation result: positions, the sphere's triangles, and static = label
//! Static unless the vertex is in an organ contact pair (frozen against ANOTHER organ, so it stays surface).
std::vector<PartialMesh> partial_meshes_of(const DeformResult& result, std::int32_t organ);

}  // namespace psm
