#pragma once
// Step 4 of the assemble stage: seam relaxation. Umbrella (uniform Laplacian) smoothing, by default as Taubin's
// lambda|mu pair so that the seam does not shrink, of the seam vertices and
// `rings` rings of neighbours around them, every other vertex fixed, a few explicit iterations. After each iteration
// the whole surface is checked for self-intersection with CGAL (exact predicates); an iteration that would create one
// is retried with half the step, and dropped (smoothing stops) after three halvings; with min_angle_deg, the
// vertices of faces a step would thin below it stay put in that step.
#include <cstdint>
#include <vector>

#include "pipeline/mesh.h"

namespace psm {

struct SeamSmoothingOptions {
  int rings = 2;          //!< rings of neighbours around the seam that move too
  int iterations = 30;
  double step = 0.5;      //!< lambda, (0, 1]
  //! Taubin's mu: when < 0, every iteration is a lambda step followed by a mu step (v <- v + mu (mean - v)), which
  //! keeps the volume; 0 = plain umbrella smoothing (shrinks). In (-1, 0].
  double taubin_mu = -0.53;
  //! > 0: the vertices of a face whose smallest angle a step would bring below this (degrees), or below its smallest
  //! angle before the smoothing where that was already smaller, keep their positions in that step (and the step is
  //! retried with half the step size if such a face is left).
  double min_angle_deg = 0.0;
};

struct SeamSmoothingResult {
  std::vector<Vec3> positions;   //!< #V, smoothed
  int iterations_done = 0;       //!< iterations kept
  int halvings = 0;              //!< step halvings forced by an intersection
  std::int64_t moved_vertices = 0;
  double max_move_mm = 0.0;      //!< largest displacement of a vertex from its input position
};

//! Smooths `mesh` near `seam_vertices` as described above. The input must be closed and free of self-intersection.
//! \throw psm::InvalidInput on bad options or an index out of range.
SeamSmoothingResult smooth_seam(const SurfaceMesh& mesh, const std::vector<std::int32_t>& seam_vertices,
                                const SeamSmoothingOptions& options);

//! Untangling before the relaxation (the zipper's bands can cross a rim that curls over, or each other): while the
//! surface self-intersects (CGAL exact predicates), the vertices of the intersecting faces and `rings` rings around
//! them take an umbrella step; a step is kept when it does not add intersecting pairs, and each step that does not
//! remove one widens the region by a ring. Stops when none is left or after `iterations` steps.
struct UntangleOptions {
  int rings = 1;
  int max_rings = 6;
  int iterations = 40;
  double step = 0.5;  //!< lambda, (0, 1]
};

struct UntangleResult {
  std::vector<Vec3> positions;  //!< #V
  std::int64_t pairs_before = 0, pairs_after = 0;
  int iterations_done = 0;
  double max_move_mm = 0.0;
};

//! \throw psm::InvalidInput on bad options.
UntangleResult untangle_surface(const SurfaceMesh& mesh, const UntangleOptions& options);

}  // namespace psm
