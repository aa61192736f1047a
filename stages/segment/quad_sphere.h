#pragma once
// Quad-spheres (METHOD.md §1): the deformable template of the segment stage. A cube whose faces are divided into
// side x side cells, one vertex per cell centre, projected onto the unit sphere with the equal-angle (tangent) cube map
// x = tan(pi/4 * u), u in (-1, 1), which keeps edge lengths within a factor 1.4 of each other (max/min 1.35 at
// side 16, 1.38 at 32, 1.40 at 64; the plain gnomonic projection x = u gives 2.34 and 2.40). Every vertex has exactly
// 4 neighbours and lies on two closed, ordered contours. The connectivity is fixed: deformation only moves positions.
#include <array>
#include <cstdint>
#include <vector>

#include "pipeline/geometry.h"

namespace psm {

//! A vertex's place on one contour.
struct RingSlot {
  std::int32_t ring = -1;      //!< index into QuadSphere::rings
  std::int32_t position = -1;  //!< index into that ring's vertex list
};

//! Unit quad-sphere. V = 6 * side^2 vertices, F = 12 * side^2 - 4 triangles, 3 * side rings of 4 * side vertices.
//! Vertex numbering: face f = 2 * a + (sign > 0) for the face with outward normal +-e_a, then id = f * side^2 + i *
//! side
//! + j, where i, j index the cell along the face's tangent axes (a+1)%3 and (a+2)%3.
struct QuadSphere {
  int side = 0;
  std::vector<Vec3> unit_positions;  //!< #V, on the unit sphere, centred at the origin
  //! #V; counter-clockwise seen from outside. neighbours[0] / [2] are the predecessor / successor on ring_slots[0]'s
  //! ring, neighbours[1] / [3] on ring_slots[1]'s ring (predecessor or successor, whichever keeps the CCW order).
  std::vector<std::array<std::int32_t, 4>> neighbours;
  //! #F; the cell-centre graph triangulated: 2 triangles per cube-surface grid point (4 cells around it), 1 per cube
  //! corner (3 cells). Closed, genus 0, counter-clockwise seen from outside (outward normals).
  std::vector<std::array<std::int32_t, 3>> triangles;
  //! 3 * side rings: ring a * side + k is the loop around cube axis a at the k-th cell layer along a, 4 * side vertices
  //! ordered counter-clockwise about +e_a; consecutive vertices (and last -> first) are neighbours.
  std::vector<std::vector<std::int32_t>> rings;
  std::vector<std::array<RingSlot, 2>> ring_slots;  //!< #V; the two rings through each vertex, around different axes
};

//! Builds the unit quad-sphere with side x side cells per cube face. \throw psm::InvalidInput unless 2 <= side <= 4096.
QuadSphere make_quad_sphere(int side);

//! Vertex positions of `sphere` scaled to `radius_mm` and moved to `centre_lps_mm` (LPS, millimetres), #V.
//! \throw psm::InvalidInput when the centre is not finite or the radius is not finite and > 0.
std::vector<Vec3> place_sphere(const QuadSphere& sphere, const Vec3& centre_lps_mm, double radius_mm);

}  // namespace psm
