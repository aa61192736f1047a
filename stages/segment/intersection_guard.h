#pragma once
// Intersection guard: the final safety net of each deformation iteration. The vertex-based detectors
// (self_intersection.h, intermesh.h) make crossings rare; this module makes "no mesh self-intersects and no two meshes
// intersect" hold after every iteration. It finds the intersecting triangle pairs of a configuration exactly and
// reverts vertices to their known-clean positions until none is left.
//
// Semantics are those of CGAL 5.5's Polygon_mesh_processing with the Epick kernel (exact predicates on the double
// coordinates), so the verdicts equal PMP::does_self_intersect / PMP::do_intersect:
//  * within one mesh (self_intersections.h, do_faces_intersect): triangles sharing an edge (two vertex indices)
//    intersect only when the four points are coplanar and the two opposite vertices lie on the same side of the edge
//    (a fold-over); triangles sharing one vertex intersect only when the edge of either one opposite the shared vertex
//    meets the other triangle (closed sets: touching counts); other pairs intersect when the closed triangles meet;
//  * a degenerate triangle (collinear vertices, exact test) is invalid on its own: reported as the pair (m, t, m, t)
//    and, like CGAL's self_intersections, tested against nothing else;
//  * between meshes (PMP::do_intersect with its default do_overlap_test_of_bounded_sides = false): closed triangles
//    that meet, touching included; one closed mesh nested inside another without the surfaces meeting is not an
//    intersection. Degenerate triangles are not tested against other meshes (a CGAL precondition violation there).
// Sharing is by vertex index, which equals CGAL's halfedge adjacency on manifold meshes such as quad-spheres.
//
// Candidates come from a uniform grid (hashed into buckets) over the triangles' bounding boxes, not all pairs: each
// pair whose closed boxes overlap is tested once, in the cell holding the low corner of the boxes' intersection;
// triangles covering more than 512 cells are tested against all boxes instead. Nearly all candidates of a smooth mesh
// are neighbours sharing a vertex v; they are settled at once by an exact certificate on v's star: projected along its
// dominant normal axis, every fan triangle keeps a strict orientation (exact 2-D orientation predicates) and the link
// winds once around v, so the projections of two fan triangles meet only at v or along their shared edge, and so do the
// triangles (a failed certificate only means the per-pair tests run). The remaining pairs are settled by statically
// filtered plane-side tests, and CGAL's do_intersect decides what those leave.
#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <vector>

#include "pipeline/geometry.h"

namespace psm {

//! One closed triangle mesh as views (the caller owns the data).
struct GuardMesh {
  std::span<const std::array<std::int32_t, 3>> triangles;  //!< #F, indices into positions_lps_mm, 3 distinct each
  std::span<const Vec3> positions_lps_mm;                  //!< #V, LPS millimetres, finite
};

//! An intersecting pair, (mesh_a, tri_a) < (mesh_b, tri_b); equal halves = a degenerate triangle on its own.
struct TrianglePair {
  std::int32_t mesh_a = -1, tri_a = -1, mesh_b = -1, tri_b = -1;
  auto operator<=>(const TrianglePair&) const = default;
};

struct IntersectionQueryOptions {
  //! Grid cell edge; 0 = automatic: twice the mean length of the triangles' first edges. Any value gives the same
  //! pairs (it only changes the cost).
  double cell_size_mm = 0.0;
  //! Workers (over blocks of vertices, then over interleaved slabs of the grid); 0 = all cores. The result does not
  //! depend on it.
  int threads = 0;
  bool self = true;     //!< pairs within one mesh (and degenerate triangles)
  bool between = true;  //!< pairs of triangles of different meshes
  //! Keep only the first max_pairs pairs of the sorted list (bounds the output; the search itself is not shortened).
  std::size_t max_pairs = std::numeric_limits<std::size_t>::max();
};

struct IntersectionQueryResult {
  std::vector<TrianglePair> pairs;      //!< sorted ascending, no duplicates, at most max_pairs
  bool truncated = false;               //!< more pairs than max_pairs were found
  std::int64_t candidates_tested = 0;   //!< wanted pairs with overlapping boxes (each decided exactly)
  std::int64_t certified_vertices = 0;  //!< vertices whose star certificate settled their neighbour pairs
  double cell_size_mm = 0.0;            //!< the cell edge used
};

//! Scratch memory (boxes, grid, stars: ~12 MB for 50k triangles) kept between calls, because fresh pages cost more
//! than the search (on the 2-core development VM a first-touch page fault took ~30 us: ~100 ms for 10 MB). Calls
//! without one use a workspace kept per calling thread until the thread ends; pass your own to control that memory.
//! A workspace must not be used by two calls at once.
class GuardWorkspace {
 public:
  GuardWorkspace();
  ~GuardWorkspace();
  GuardWorkspace(GuardWorkspace&&) noexcept;
  GuardWorkspace& operator=(GuardWorkspace&&) noexcept;
  struct Scratch;                           //!< defined in intersection_guard.cpp
  Scratch& scratch() { return *scratch_; }  //!< for intersection_guard.cpp

 private:
  std::unique_ptr<Scratch> scratch_;
};

//! All intersecting triangle pairs of `meshes` (see the header comment for what intersecting means). Deterministic,
//! independent of options.threads. `workspace`: scratch to reuse (null = the calling thread's, see GuardWorkspace).
//! \throw psm::InvalidInput when a triangle index is out of range or repeated within a triangle, a position is not
//! finite, there are 2^31 triangles or more, cell_size_mm is negative or not finite, or threads < 0.
IntersectionQueryResult find_intersecting_triangles(const std::vector<GuardMesh>& meshes,
                                                    const IntersectionQueryOptions& options = {},
                                                    GuardWorkspace* workspace = nullptr);

struct GuardOptions {
  double cell_size_mm = 0.0;  //!< as IntersectionQueryOptions::cell_size_mm
  int threads = 0;            //!< as IntersectionQueryOptions::threads; the result does not depend on it
  bool self = true;           //!< guard against self-intersections
  bool between = true;        //!< guard against intersections between meshes
};

struct GuardResult {
  //! Per mesh, ascending: vertices whose `after` position differed from `before` and was set back to it.
  std::vector<std::vector<std::int32_t>> reverted;
  //! Per mesh, ascending: the subset of `reverted` set back for a pair with a triangle of another mesh (a contact).
  std::vector<std::vector<std::int32_t>> reverted_between;
  int rounds = 0;                            //!< detect-and-revert rounds that found pairs (0: `after` was clean)
  std::int64_t pairs_found_first_round = 0;  //!< intersecting pairs of the tentative configuration
  std::int64_t total_reverted = 0;           //!< sum of reverted sizes
};

//! Makes `after` intersection-free by reverting vertices to `before`. Each round finds the intersecting pairs (the
//! first round those with a triangle that has a moved vertex, later rounds those with a triangle incident to a vertex
//! reverted in the previous round; both exact, as a pair of unmoved triangles lies at `before`, which is clean) and
//! sets every vertex of both triangles of each pair back to its `before` position. Deterministic, independent of
//! options.threads; `workspace` as in find_intersecting_triangles. Terminates because every round reverts a vertex or
//! throws. `before[m]` gives mesh m's triangles and its positions at the start of the iteration, which must be clean;
//! its spans must not alias `after`. Pairs of unmoved triangles are never tested, so an unclean `before` is only
//! noticed where a reverted triangle meets it.
//! \throw psm::InvalidInput as find_intersecting_triangles, or when the number of meshes or of a mesh's positions in
//! `after` differs from `before`. \throw psm::InternalError when a pair found intersects with all its vertices at
//! their `before` positions (the message names it): `before` was not clean.
GuardResult revert_until_clean(const std::vector<GuardMesh>& before, std::vector<std::vector<Vec3>>& after,
                               const GuardOptions& options = {}, GuardWorkspace* workspace = nullptr);

}  // namespace psm
