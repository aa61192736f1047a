#pragma once
// Self-intersecting triangle pairs of one surface, with CGAL 5.5's semantics (Epick kernel: exact predicates on the
// double coordinates), as in PMP::self_intersections:
//  * an exactly collinear triangle is reported on its own as (f, f) and tested against nothing else;
//  * two triangles sharing an edge intersect only when they are coplanar and fold onto each other (the opposite
//    vertices on the same side of the edge); a duplicate triangle (same three vertices) always intersects its twin;
//  * two triangles sharing one vertex intersect when the edge of either opposite that vertex meets the other;
//  * other pairs intersect when the closed triangles meet (touching counts).
// Sharing is by vertex index. On a mesh that CGAL::Surface_mesh can represent (manifold, consistently oriented, no
// duplicate faces) PMP::self_intersections itself runs; otherwise the same tests run on the triangle soup, with
// candidates from CGAL's box_self_intersection_d, so non-manifold input never throws.
#include <cstdint>
#include <utility>
#include <vector>

#include "pipeline/mesh.h"
#include "stages/validate/surface_topology.h"

namespace psm {

enum class SelfIntersectionMethod {
  Automatic,     //!< PMP::self_intersections on a CGAL::Surface_mesh when it can hold the faces, else the soup
  TriangleSoup,  //!< always the soup path (same verdicts; used to cross-check the two)
};

struct SurfaceIntersectionResult {
  std::vector<std::pair<std::int32_t, std::int32_t>> pairs;  //!< face indices of `mesh`, i <= j, sorted, unique
  bool used_surface_mesh = false;                            //!< PMP::self_intersections on a Surface_mesh ran
};

//! Intersecting pairs among the usable faces of `mesh` (topology from analyze_topology of the same mesh).
SurfaceIntersectionResult find_surface_self_intersections(const SurfaceMesh& mesh, const SurfaceTopology& topo,
                                               SelfIntersectionMethod method = SelfIntersectionMethod::Automatic);

}  // namespace psm
