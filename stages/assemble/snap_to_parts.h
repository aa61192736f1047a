#pragma once
// After the mask-surface fallback: the reconstructed surface is pulled back onto the partial meshes where it lies
// near them. The union mask's seam fill, closing and blur move the reconstructed surface off the partial meshes (on
// the real livers its volume was 12-32 % above theirs); only the bridges between meshes and the filled tunnels
// need to leave them. Each iteration relaxes every vertex tangentially, then moves each vertex toward its closest
// point on the partial meshes' free faces (those without a static vertex) when that point is within reach_mm and the
// face's normal agrees with the vertex normal (so membranes spanning a gap or a tunnel, whose normals cross the walls
// there, stay), by at most max_step_mm. Triangles whose smallest angle would fall below min_angle_deg, edges folded
// sharper than max_fold_deg, then every intersection the moves create (psm::revert_until_clean, exact predicates), are
// set back to the iteration's start. The surface keeps its connectivity, and as it starts intersection-free and every
// iteration ends intersection-free with moves shorter than the thinnest sheet of the mask surface, its topology too.
#include <cstdint>
#include <vector>

#include "pipeline/mesh.h"
#include "stages/assemble/assemble_options.h"

namespace psm {

struct SnapOptions {
  double reach_mm = 3.0;        //!< farther from the free faces than this, a vertex is not pulled (> 0)
  double max_step_mm = 0.5;     //!< largest move of a vertex per iteration (> 0)
  double min_normal_cos = 0.5;  //!< the closest face's normal . the vertex normal must be at least this, [-1, 1]
  double relax = 0.5;           //!< tangential relaxation share per iteration, [0, 1]
  double min_angle_deg = 10.0;  //!< moves that make a triangle angle smaller than this are set back, [0, 60)
  //! Moves that fold an edge (angle between its two face normals) beyond this are set back, (0, 180]; 180 = off.
  //! Sharp creases are where TetGen, keeping the boundary, has to leave slivers.
  double max_fold_deg = 60.0;
  int iterations = 12;  //!< at most; stops early when no vertex moves more than 1e-3 mm (>= 0)
  int threads = 0;      //!< 0 = all cores; the result does not depend on it
};

struct SnapResult {
  std::vector<Vec3> positions;  //!< #V of the input surface
  int iterations_done = 0;
  std::int64_t snapped_vertices = 0;   //!< within 1e-3 mm of their pull target at the end
  std::int64_t reverted_by_angle = 0;  //!< vertex set-backs for the angle bound, over all iterations
  std::int64_t reverted_by_fold = 0;   //!< vertex set-backs for the fold bound, over all iterations
  std::int64_t reverted_by_guard = 0;  //!< vertex set-backs for intersections, over all iterations
  double max_move_mm = 0.0;            //!< largest distance of a vertex from its input position
};

//! Pulls `surface` (closed, intersection-free, outward) onto the free faces of `parts` as described above.
//! Deterministic. \throw psm::InvalidInput on bad options, an empty surface or parts without a free face;
//! psm::InternalError when the input surface self-intersects (the guard needs a clean start).
SnapResult snap_to_parts(const SurfaceMesh& surface, const std::vector<PartialMesh>& parts,
                         const SnapOptions& options = {});

}  // namespace psm
