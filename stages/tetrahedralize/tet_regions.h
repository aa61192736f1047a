#pragma once
// Input checks and region seeds for the tetrahedralize stage: closedness of an organ surface and a point strictly inside
// it (organs are concave, so the vertex centroid is not used). The inside test is stages/segment/rasterize.h's
// point_inside.
#include <string>

#include "pipeline/geometry.h"
#include "pipeline/mesh.h"

namespace psm {

//! Throws psm::InvalidInput unless `surface` is a closed, consistently oriented 2-manifold triangle mesh with valid
//! indices, finite coordinates, no degenerate (zero-area) or repeated triangle and a positive enclosed volume
//! (outward triangles). The message names the organ, the problem ("open: 12 boundary edges, e.g. vertices 3-7"), and
//! the first offending element. `what` prefixes the message.
void check_closed_surface(const SurfaceMesh& surface, const std::string& what);

//! A point strictly inside a closed, outward surface: from the centroids of the 16 largest triangles, a ray is cast
//! inward along the normal to the first other triangle hit; the candidate is the middle of that segment, kept when
//! point_inside (stages/segment/rasterize.h: ray parity with simulation-of-simplicity ties) holds, and the candidate with the longest segment wins. \throw psm::InvalidInput when none is inside
//! (a surface that is not closed or inside out).
Vec3 interior_point(const SurfaceMesh& surface);

}  // namespace psm
