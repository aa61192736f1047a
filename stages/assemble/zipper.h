#pragma once
// Steps 2-3 of the assemble stage: pairing the boundary loops that face each other across a contact gap, and the
// zipper (Guezic et al. 2001 style) that closes the band between two paired loops with triangles, choosing the
// diagonals by dynamic programming (Fuchs-Kedem-Uselton: minimal total diagonal length), started at the closest pair.
#include <cstdint>
#include <string>
#include <vector>

#include "stages/assemble/assemble_options.h"

namespace psm {

//! A boundary loop of one partial mesh, by indices into a vertex array shared by all meshes. vertices[i] ->
//! vertices[i + 1] is a half-edge of a face of that mesh (the orientation boundary_loops gives).
struct BoundaryLoop {
  std::int32_t mesh = 0;
  std::vector<std::int32_t> vertices;
};

struct LoopPairing {
  std::vector<std::pair<std::int32_t, std::int32_t>> pairs;  //!< indices into the loops (or arcs), first < second
  std::vector<std::int32_t> unpaired;                        //!< loops (arcs) in no pair
  std::vector<std::string> problems;                         //!< one line per unpaired loop (arc): why
};

//! Pairs loops of different meshes: loops L and M pair when each is the other's best match (the loop holding the
//! nearest foreign loop vertex of most of its vertices), at least options.min_pair_share of each loop's vertices
//! have their nearest foreign loop vertex on the partner, and the mean nearest-vertex distance each way is at most
//! options.max_pair_distance_mm. Brute force, O((total loop vertices)^2). \throw psm::InvalidInput on an index out
//! of range.
LoopPairing pair_loops(const std::vector<Vec3>& positions, const std::vector<BoundaryLoop>& loops,
                       const AssembleOptions& options);

//! The band of a.size() + b.size() triangles closing the gap between loop a and loop b (both in their own meshes'
//! boundary orientation, which for facing holes run in opposite directions). Every band triangle holds the reversed
//! boundary edge of a or b, so the band's orientation agrees with both meshes; a closed, consistently oriented mesh
//! results when the band is added to the two open meshes: zip_chains from the closest pair of vertices around both
//! loops back to it. \throw psm::InvalidInput when a loop has < 3 vertices.
std::vector<Triangle> zip_loops(const std::vector<Vec3>& positions, const std::vector<std::int32_t>& a,
                                const std::vector<std::int32_t>& b);

//! The band of (a.size() - 1) + (b.size() - 1) triangles between open chains a and b, each in its own mesh's boundary
//! orientation (facing, so they run in opposite directions: a.front() faces b.back()), from the diagonal
//! (a.front(), b.back()) to (a.back(), b.front()), diagonals chosen by dynamic programming (least total length). Every
//! band triangle holds a reversed boundary edge of a or b. \throw psm::InvalidInput when a chain is empty.
std::vector<Triangle> zip_chains(const std::vector<Vec3>& positions, const std::vector<std::int32_t>& a,
                                 const std::vector<std::int32_t>& b);

}  // namespace psm
