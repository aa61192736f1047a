#pragma once
// Independent checks for the intersection guard's tests: CGAL 5.5 Polygon_mesh_processing on a CGAL::Surface_mesh with
// the Epick kernel (exact predicates), built from the same plain arrays. Nothing here shares code with psmesh.
#include <array>
#include <cstdint>
#include <utility>
#include <vector>

#include "pipeline/geometry.h"

namespace psm::test {

using Triangles = std::vector<std::array<std::int32_t, 3>>;

//! PMP::does_self_intersect. Degenerate faces count as self-intersecting (CGAL reports them as (f, f)).
//! \throw std::invalid_argument when the triangles do not form a manifold Surface_mesh (add_face fails).
bool cgal_self_intersects(const std::vector<Vec3>& pos, const Triangles& tris);

//! PMP::self_intersections: the intersecting face pairs (i, j), i <= j (i == j: a degenerate face), sorted.
std::vector<std::pair<std::int32_t, std::int32_t>> cgal_self_intersecting_pairs(const std::vector<Vec3>& pos,
                                                                                const Triangles& tris);

//! PMP::do_intersect(a, b) with CGAL 5.5's default do_overlap_test_of_bounded_sides = false: true when a triangle of
//! a meets a triangle of b (closed triangles, touching counts). A mesh nested inside the other without the surfaces
//! meeting is NOT an intersection here; see cgal_meshes_overlap. \throw std::invalid_argument on a degenerate face
//! (a precondition of CGAL's triangle-triangle test) or a non-manifold mesh.
bool cgal_meshes_intersect(const std::vector<Vec3>& a_pos, const Triangles& a_tris, const std::vector<Vec3>& b_pos,
                           const Triangles& b_tris);

//! PMP::do_intersect(a, b) with do_overlap_test_of_bounded_sides(true): the surfaces meet, or one closed mesh lies
//! inside the other's bounded side. Both meshes must be closed. \throw as cgal_meshes_intersect.
bool cgal_meshes_overlap(const std::vector<Vec3>& a_pos, const Triangles& a_tris, const std::vector<Vec3>& b_pos,
                         const Triangles& b_tris);

//! Every pair (face of a, face of b) whose closed triangles meet, sorted; from an AABB tree of b queried with each
//! face of a (CGAL's Triangle_3 / Triangle_3 do_intersect). \throw as cgal_meshes_intersect.
std::vector<std::pair<std::int32_t, std::int32_t>> cgal_intersecting_pairs_between(const std::vector<Vec3>& a_pos,
                                                                                   const Triangles& a_tris,
                                                                                   const std::vector<Vec3>& b_pos,
                                                                                   const Triangles& b_tris);

}  // namespace psm::test
