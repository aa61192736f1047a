#pragma once
// Plain data of the assemble stage (METHOD.md §4): the partial meshes of one organ as the segment stage leaves them
// (closed quad-spheres with static contact vertices) and the options of every step. Light header.
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/params.h"
#include "stages/assemble/mask_surface_fill.h"

namespace psm {

using Triangle = std::array<std::int32_t, 3>;

//! One closed partial mesh of an organ: CCW-from-outside triangles, LPS mm, and a flag per vertex (1 = static, i.e.
//! frozen at a contact with another mesh of the same organ).
struct PartialMesh {
  std::vector<Vec3> vertices_lps_mm;
  std::vector<Triangle> triangles;
  std::vector<std::uint8_t> is_static;  //!< #V
};

struct AssembleOptions {
  //! Loop pairing: two boundary loops of different meshes are paired only when the mean distance (mm) from each
  //! loop's vertices to the nearest vertex of the other is at most this (contact gaps are 0-2 voxels, but contact
  //! patches of different extent on the two sides leave the rims farther apart: the phantom's 4.2-4.3 mm).
  double max_pair_distance_mm = 6.0;
  //! Loop pairing: at least this share of each loop's vertices must have their nearest foreign loop vertex on the
  //! partner loop (otherwise the loop faces several meshes, a junction the zipper does not handle). In (0, 1].
  double min_pair_share = 0.9;
  //! Junctions (junctions.h): loops left unpaired are split into arcs by the mesh they face; runs of fewer than this
  //! many vertices facing another mesh join their longer neighbour run. >= 1.
  int junction_min_arc_vertices = 3;
  //! Junctions: after the arcs are zipped, the holes left where their bands meet are filled when they have at most
  //! this many vertices (a triple junction leaves about six); a larger hole fails the stitch. 0 = no junctions (the
  //! stitch pairs whole loops only).
  int junction_max_hole_vertices = 24;
  //! Stitch: a zipped surface whose bands cross faces nearby (a rim that curls over, facing loops several voxels
  //! apart) is untangled by local umbrella steps (untangle_surface in seam_smoothing.h), at most this many; 0 = off
  //! (the stitch then fails on any crossing).
  int untangle_iterations = 40;
  //! Stitch: a zipped surface with an angle below this (degrees) is meshed again through its own mask (the
  //! mask_voxel_rel grid) by the mask surface's Delaunay mesher and criteria, no seam filled, closed by 0, else 0.5,
  //! else 1 voxel (the smallest that leaves no handle where two sheets come closer than the mask's voxel). The
  //! partial meshes keep the slivers of squeezed quad-spheres (the phantom's down to 0.12 deg) that TetGen, keeping
  //! the boundary, turns into slivers of its own (phantom, zipped triangles: radius-edge ratio up to 37-75; meshed
  //! again: 1.62). Zipped surfaces without such angles keep their triangles (meshing again at half a voxel costs
  //! fidelity: on the 1.5 mm fixtures up to 1.7 mm from the partial meshes, -1.4 % volume). 0 = never.
  double stitch_resurface_below_deg = 10.0;
  //! Stitch, meshed again: the new surface's seam is relaxed as the zipped one is (smoothing_*), the vertices of a
  //! face a step would make an angle below this (degrees; the mesher's own bound), or below the face's angle before,
  //! keeping their place in that step. Phantom, 2026-12-24, seam / rest dihedral p95 and TetGen's largest
  //! radius-edge ratio (-q 1.5): 24 deg: 17.5 / 21.6 deg, 1.62; 20 deg: 17.2 / 21.5 deg, 1.97; 15 deg: 17.1 / 21.5
  //! deg, 2.10; the mask surface: no seam, 1.73. 0 = unbounded.
  double stitch_smoothing_min_angle_deg = 25.0;
  //! Stitch: a result with a triangle angle below this (degrees) is refused and the fallbacks run. 0 = off.
  double stitch_min_angle_deg = 1.0;
  //! Seam relaxation: umbrella smoothing of the seam vertices and this many rings around them (others fixed).
  int smoothing_rings = 2;
  int smoothing_iterations = 30;
  double smoothing_step = 0.5;  //!< lambda of v <- v + lambda (mean(neighbours) - v), (0, 1]
  double smoothing_taubin_mu = -0.53;  //!< Taubin's mu step after each lambda step; 0 = plain umbrella, (-1, 0]
  //! Union fallback: each static vertex moves towards the nearest other mesh by its gap to it plus this margin
  //! (mm), so that touching meshes overlap before the CGAL union. With 0.4 the 4- and 8-mesh fixtures (1.5 mm voxels)
  //! need the UnionWide retry (a tunnel along the junction line); 0.8 closes it at once but its rim bumps put the
  //! result up to 1.64 mm (> 1 voxel) from the partial meshes.
  double union_margin_mm = 0.4;
  //! Union fallback: isotropic remeshing of the faces within this many rings of the intersection curve (0 = off).
  int union_remesh_rings = 2;
  //! Union fallback: a result with a triangle angle below this (degrees) is refused and the next path runs.
  //! Corefinement leaves needles where dilated meshes graze each other, away from the remeshed band; a phantom
  //! union with a 0.011 deg angle passed validation but TetGen, keeping the boundary (-Y), then returned boundary
  //! faces up to 0.56 mm off the surface. 0 = off.
  double union_min_angle_deg = 1.0;
  //! Which paths may run (for tests and diagnosis); the fallbacks run only when the paths before them fail.
  bool try_stitch = true;
  bool try_union = true;
  //! Last fallback (mask_surface.h): the surface of the union mask, rasterised at mask_voxel_rel x voxel_mm, seams
  //! up to mask_seam_gap_voxels x voxel_mm wide filled, meshed by CGAL's Delaunay surface mesher.
  bool try_mask_surface = true;
  double mask_voxel_rel = 0.5;
  //! Mask fallback: the grid holds at most this many million voxels; a larger organ box (a fine exam: a liver on a
  //! 0.8 mm CT needs about 114 M at half a voxel) gets a coarser grid spacing instead, so the fallback's memory
  //! (about 30-35 bytes per grid voxel, whole process) and time stay bounded whatever the exam's resolution.
  //! 0 = no limit; otherwise at least 1.
  double mask_max_mvoxels = 100.0;
  double mask_seam_gap_voxels = 3.0;
  double mask_closing_voxels = 1.5;
  //! Mask fallback: thin the closing's fill back to the union mask where it has no topological role, keeping the
  //! sheets that close its tunnels, grown by this many mask voxels on each side; < 0 = off (the whole closing).
  int mask_thin_grow_voxels = 1;
  //! Mask fallback: >= 0 limits the seam fill to within (mask_seam_gap_voxels + this) voxels of the static vertices
  //! of two meshes, so it fills the gaps between contact patches but not the open creases beyond their rims
  //! (MaskSurfaceOptions::seam_anchor_mm); < 0 = the seam fill wherever two meshes are close. With 0 instead of off
  //! (2026-12-23, one run each), the volume against the partial meshes plus their contact gap: phantom +1.65 ->
  //! +0.91 %, CT +7.9 -> +5.9 %, MR01/02/03/05 +3.4/3.5/3.7/5.7 -> +2.7/3.1/3.6/5.3 %; the largest distance to the
  //! partial meshes dropped on five of six (e.g. MR01 4.5 -> 3.5 mm; MR02 5.14 -> 5.18 mm); the surface masks' Dice
  //! moved by -0.003 to +0.004.
  double mask_seam_anchor_voxels = 0.0;
  //! Mask fallback: the seam fill (mask_surface.h SeamFill): dilation (mask_seam_gap_voxels, mask_seam_anchor_voxels),
  //! bridges (contact_bridges.h, up to mask_bridge_length_voxels long), or bridges-first: per closing, the bridges
  //! when their closed mask has no handle, else the dilation fill.
  SeamFill mask_seam_fill = SeamFill::BridgesFirst;
  double mask_bridge_length_voxels = 3.0;
  //! Mask fallback (snap_to_parts.h): the reconstructed surface is pulled back onto the partial meshes' free faces
  //! within this reach (work voxels), a quarter voxel per iteration, keeping every triangle angle above
  //! mask_snap_min_angle_deg (or where it was); 0 = off.
  double mask_snap_reach_voxels = 0.0;
  double mask_snap_min_angle_deg = 10.0;
  //! The work volume's voxel (mm), set by the assemble stage from the segment stage's grid (not a user parameter).
  double voxel_mm = 1.0;

  std::vector<Param> params() {
    return {real("max_pair_distance_mm", max_pair_distance_mm, 0.0, 1000.0, "mm",
                 "boundary loops of two meshes are stitched only when this close on average"),
            real("min_pair_share", min_pair_share, 0.01, 1.0, "",
                 "share of a loop's vertices whose nearest foreign loop is the partner"),
            integer("junction_min_arc_vertices", junction_min_arc_vertices, 1, 1000, "",
                    "junctions: shorter runs of loop vertices facing another mesh join their neighbour run"),
            integer("junction_max_hole_vertices", junction_max_hole_vertices, 0, 1000, "",
                    "junctions: fill the holes left between zipped arcs up to this size; 0 = whole loops only"),
            integer("untangle_iterations", untangle_iterations, 0, 10000, "",
                    "stitch: local umbrella steps that untangle crossing bands; 0 = off"),
            real("stitch_resurface_below_deg", stitch_resurface_below_deg, 0.0, 30.0, "deg",
                 "stitch: a zipped surface with an angle below this is meshed again through its mask; 0 = never"),
            real("stitch_smoothing_min_angle_deg", stitch_smoothing_min_angle_deg, 0.0, 30.0, "deg",
                 "stitch, meshed again: seam relaxation steps keep every angle above this; 0 = unbounded"),
            real("stitch_min_angle_deg", stitch_min_angle_deg, 0.0, 30.0, "deg",
                 "stitch: refuse a result with a triangle angle below this; 0 = off"),
            integer("smoothing_rings", smoothing_rings, 0, 100, "", "seam relaxation: rings around the seam"),
            integer("smoothing_iterations", smoothing_iterations, 0, 10000, "", "seam relaxation: iterations"),
            real("smoothing_step", smoothing_step, 1e-3, 1.0, "", "seam relaxation: Taubin lambda"),
            real("smoothing_taubin_mu", smoothing_taubin_mu, -1.0, 0.0, "", "seam relaxation: Taubin mu; 0 = umbrella"),
            real("union_margin_mm", union_margin_mm, 0.0, 100.0, "mm",
                 "union fallback: overlap given to touching meshes before the CGAL union"),
            integer("union_remesh_rings", union_remesh_rings, 0, 100, "",
                    "union fallback: remesh this many rings around the intersection curve; 0 = off"),
            real("union_min_angle_deg", union_min_angle_deg, 0.0, 30.0, "deg",
                 "union fallback: refuse a result with a triangle angle below this; 0 = off"),
            flag("try_stitch", try_stitch, "try the zipper stitch before the union fallback"),
            flag("try_union", try_union, "fall back to the CGAL union when stitching fails"),
            flag("try_mask_surface", try_mask_surface,
                 "last fallback: mesh the surface of the union mask when stitching and the union fail"),
            real("mask_voxel_rel", mask_voxel_rel, 0.05, 10.0, "", "mask fallback grid spacing, fraction of a voxel"),
            or_zero(real("mask_max_mvoxels", mask_max_mvoxels, 1.0, 100000.0, "M voxels",
                         "mask fallback: largest grid (0 = no limit); a larger organ box gets a coarser spacing")),
            real("mask_seam_gap_voxels", mask_seam_gap_voxels, 0.0, 100.0, "voxels",
                 "mask fallback: gaps up to this wide between two meshes are filled"),
            real("mask_seam_anchor_voxels", mask_seam_anchor_voxels, -1.0, 100.0, "voxels",
                 "mask fallback: seam fill only this far beyond the gap from static vertices of two meshes; < 0 = off"),
            choice("mask_seam_fill", mask_seam_fill,
                   {{SeamFill::Dilation, "dilation"},
                    {SeamFill::Bridges, "bridges"},
                    {SeamFill::BridgesFirst, "bridges-first"}},
                   "mask fallback seam fill: dilation = voxels near two meshes, bridges = prisms across the contact "
                   "gaps, bridges-first = per closing the bridges unless they leave handles, else dilation"),
            real("mask_bridge_length_voxels", mask_bridge_length_voxels, 0.01, 100.0, "voxels",
                 "mask fallback: longest contact bridge"),
            real("mask_closing_voxels", mask_closing_voxels, 0.0, 100.0, "voxels",
                 "mask fallback: morphological closing radius (removes thin tunnels)"),
            integer("mask_thin_grow_voxels", mask_thin_grow_voxels, -1, 10, "mask voxels",
                    "mask fallback: keep of the closing only the sheets that close tunnels, grown by this; -1 = off"),
            real("mask_snap_reach_voxels", mask_snap_reach_voxels, 0.0, 100.0, "voxels",
                 "mask fallback: pull the surface back onto the partial meshes within this reach; 0 = off"),
            real("mask_snap_min_angle_deg", mask_snap_min_angle_deg, 0.0, 59.0, "deg",
                 "mask fallback: pulls that make a triangle angle smaller than this are set back")};
  }
};

//! assemble.mask_max_mvoxels as a voxel count (MaskSurfaceOptions::max_grid_voxels, estimate_run_memory); 0 = none.
inline std::int64_t mask_grid_max_voxels(const AssembleOptions& o) {
  return static_cast<std::int64_t>(std::llround(o.mask_max_mvoxels * 1e6));
}

}  // namespace psm
