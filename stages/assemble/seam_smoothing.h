#pragma once
// Step 4 of the assemble stage: seam relaxation. Umbrella (uniform Laplacian) smoothing, by default as Taubin's
// lambda|mu pair so that the seam does not shrink, of the seam vertices and
// `rings` rings of neighbours around them, every other vertex fixed, a few explicit iterations. After each iteration
// the whole surface is checked for self-intersection with CGAL (exact predicates); an iteration that would create one
// is retried with half the step, and dropped (smoothing stops) after three halvings.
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

}  // namespace psm
