#pragma once
// Junctions of the assemble stage's stitch (METHOD.md §4 beyond the thesis): where three or more partial meshes meet,
// a boundary loop faces several meshes, so whole loops do not pair. Such loops are split into arcs by the mesh each
// vertex's nearest foreign loop vertex lies on; facing arcs of two meshes pair and are zipped as open chains, and the
// small holes left where the bands of a junction meet are filled by a minimum-area triangulation. (The open-chain
// zipper is zip_chains in zipper.h.)
#include <cstdint>
#include <string>
#include <vector>

#include "stages/assemble/assemble_options.h"
#include "stages/assemble/zipper.h"

namespace psm {

//! A run of consecutive vertices of one boundary loop whose nearest foreign loop vertices lie on one other mesh.
struct LoopArc {
  std::int32_t loop = -1;              //!< index into the loops
  std::int32_t mesh = -1;              //!< the loop's mesh
  std::int32_t facing_mesh = -1;       //!< the mesh it faces
  std::vector<std::int32_t> vertices;  //!< in loop order
  bool closed = false;                 //!< the whole loop faces one mesh (vertices is the loop)
};

//! Splits every loop into arcs. Each vertex takes the mesh of its nearest loop vertex of another mesh; runs shorter
//! than min_arc_vertices (noise where two contacts meet) take the label of the longer neighbouring run, repeatedly,
//! while the loop holds more than one run. Brute force over the loop vertices. \throw psm::InvalidInput on an index
//! out of range or min_arc_vertices < 1.
std::vector<LoopArc> split_loops_by_facing(const std::vector<Vec3>& positions, const std::vector<BoundaryLoop>& loops,
                                           int min_arc_vertices);

//! Pairs of arcs, as LoopPairing pairs loops (indices into the arcs).
using ArcPairing = LoopPairing;

//! Pairs arc X (mesh A facing B) with arc Y (mesh B facing A) when each is the other's best match (the arc of the
//! faced mesh holding the nearest vertex of most of its vertices), both are closed or both open, and the mean
//! nearest-vertex distance each way is at most options.max_pair_distance_mm.
ArcPairing pair_arcs(const std::vector<Vec3>& positions, const std::vector<LoopArc>& arcs,
                     const AssembleOptions& options);

//! The minimum-area triangulation (dynamic programming over the polygon, O(n^3)) of a hole whose boundary half-edges
//! run loop[i] -> loop[i + 1] in the faces around it; the fill holds the reversed edges, so it agrees with their
//! orientation. \throw psm::InvalidInput when the loop has fewer than 3 vertices.
std::vector<Triangle> fill_hole(const std::vector<Vec3>& positions, const std::vector<std::int32_t>& loop);

}  // namespace psm
