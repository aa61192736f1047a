#pragma once
// Capped slivers: with the input surface kept exactly (TetGen -Y), most tets below the dihedral target are flat tets
// lying on the surface with two of their faces on it (on the phantom liver 119 of the 140 tets under 10 deg). TetGen
// cannot remove them because it may not split the surface. Splitting the surface edge the two faces share at its
// midpoint keeps the surface geometry exactly (the midpoint lies on both triangles) and lets the next TetGen run
// mesh the spot differently.
#include <array>
#include <cstdint>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/mesh.h"
#include "stages/validate/tet_quality.h"

namespace psm {

//! The surface edges shared by two boundary faces of one tet whose minimum dihedral angle is below
//! `min_dihedral_deg`, each as its two end points (LPS mm, sorted lexicographically), without duplicates.
//! `boundary` = tet_boundary_faces(mesh) (contact faces between organs count as surface).
std::vector<std::array<Vec3, 2>> capped_sliver_edges(const TetMesh& mesh, const std::vector<TetBoundaryFace>& boundary,
                                                     double min_dihedral_deg);

//! Splits each edge (given by its end points' exact coordinates) of a triangle set at its midpoint: every triangle
//! using the edge becomes two with the same orientation and tag; the midpoint is appended to `points` once. Edges not
//! found are skipped. Returns the number of edges split. \pre points unique; triangles index into points.
std::size_t split_surface_edges(std::vector<Vec3>& points, std::vector<std::array<std::int32_t, 3>>& triangles,
                                std::vector<int>& triangle_tags, const std::vector<std::array<Vec3, 2>>& edges);

}  // namespace psm

namespace psm {

struct SliverSmoothingResult {
  std::size_t vertices_moved = 0;
  double min_dihedral_before_deg = 0, min_dihedral_after_deg = 0;  //!< over the whole mesh
};

//! Optimisation-based smoothing of the interior vertices of tets below `min_dihedral_deg`: each such vertex moves
//! (pattern search over 6 axis directions at steps of 1/2, 1/4, 1/8, 1/16 of its shortest incident edge, and the
//! centroid of its neighbours) to where the smallest dihedral angle over the tets around it is largest, only ever
//! improving it and never inverting a tet. Vertices on `boundary` faces (surface and organ contact faces) never move,
//! so the boundary and every region's volume stay exactly as they were. A move never raises a tet's radius-edge
//! ratio above the larger of `max_radius_edge_ratio` and the worst already around the vertex. `passes` sweeps.
SliverSmoothingResult smooth_sliver_vertices(TetMesh& mesh, const std::vector<TetBoundaryFace>& boundary,
                                             double min_dihedral_deg, double max_radius_edge_ratio, int passes = 4);

}  // namespace psm
