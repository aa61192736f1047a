#pragma once
// Step 1 of the assemble stage: delete the static (contact) vertices of a partial mesh with every face touching one,
// then strip the faces that would leave the open mesh non-manifold or with non-simple boundaries (ears: faces with
// two or three boundary edges; all faces at a vertex with two boundary fans; components other than the largest),
// and extract the boundary loops as ordered vertex cycles.
#include <cstdint>
#include <vector>

#include "stages/assemble/assemble_options.h"

namespace psm {

struct StaticRemoval {
  std::vector<Triangle> triangles;                //!< kept faces, indices into the input vertex array
  std::vector<std::vector<std::int32_t>> loops;   //!< boundary loops; a_i -> a_(i+1) is a half-edge of a kept face
  std::int64_t static_vertices = 0;               //!< static flags set in the input
  std::int64_t removed_vertices = 0;              //!< vertices referenced by no kept face (static ones included)
  std::int64_t removed_faces = 0;                 //!< all removed faces
  std::int64_t cleanup_faces = 0;                 //!< of which removed by the manifold clean-up, not for static
};

//! Removes static vertices and cleans up as described above. The input must be a closed, consistently oriented
//! triangle mesh with #V flags. \throw psm::InvalidInput on size mismatch or an index out of range;
//! psm::TopologyError when an edge is shared by more than two faces.
StaticRemoval remove_static(const PartialMesh& mesh);

//! Boundary loops of an open, edge-manifold, consistently oriented face set over `vertex_count` vertices: each loop
//! follows the boundary half-edges (a -> b of a face whose twin b -> a is in no face). \throw psm::TopologyError when
//! a vertex has more than one outgoing boundary half-edge (the boundary is not a set of simple loops).
std::vector<std::vector<std::int32_t>> boundary_loops(const std::vector<Triangle>& triangles, std::size_t vertex_count);

}  // namespace psm
