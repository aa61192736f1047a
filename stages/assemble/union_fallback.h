#pragma once
// Step 5's fallback: CGAL corefinement union (PMP::corefine_and_compute_union) of an organ's closed partial meshes
// after a controlled dilation of their contact zones: every static vertex moves towards its closest point on the
// other meshes (along its area-weighted normal when that point lies behind it) by that distance plus a margin, the
// displacement field averaged twice over the static patch, so that touching meshes overlap there. Of the union only
// the component of largest volume is kept (voids left where 3+ meshes meet become solid). The faces
// within a few rings of the intersection curves are then remeshed isotropically (CGAL PMP::isotropic_remeshing) at
// the input's median edge length; the remeshed surface is kept only if it is still valid.
#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/mesh.h"
#include "stages/assemble/assemble_options.h"

namespace psm {

struct UnionFallbackOptions {
  double margin_mm = 0.4;  //!< added to each static vertex's gap, mm, >= 0
  int remesh_rings = 2;    //!< rings around the intersection curve to remesh; 0 = off
};

struct UnionFallbackResult {
  SurfaceMesh surface;
  std::int64_t dilated_vertices = 0;
  double max_dilation_mm = 0.0;
  std::int64_t curve_vertices = 0;  //!< vertices created by the corefinement (not at an input position)
  std::vector<std::int32_t> curve_vertex_indices;  //!< into surface, before remeshing if remeshing was dropped
  std::int64_t cavities_removed = 0;  //!< union components other than the outer one (e.g. voids at junctions)
  bool remeshed = false;
  std::string note;                 //!< e.g. why remeshing was dropped
};

//! Dilates and unites the meshes as described above. \throw psm::TopologyError when a dilated mesh self-intersects
//! (after halving its dilation three times) or CGAL reports a non-manifold union; psm::InvalidInput on bad input.
UnionFallbackResult union_fallback(const std::vector<PartialMesh>& meshes, const UnionFallbackOptions& options);

}  // namespace psm
