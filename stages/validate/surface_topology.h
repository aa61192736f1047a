#pragma once
// Combinatorial analysis of a triangle surface given as plain arrays (psm::SurfaceMesh): edges and how faces use them,
// boundary loops, non-manifold edges and vertices, orientation consistency, duplicate faces, face-connected components
// and their Euler characteristic. Never throws on bad input: every defect is counted. Geometry lives in
// surface_geometry.h; surface_validation.h turns both into the report.
#include <array>
#include <cstdint>
#include <vector>

#include "pipeline/mesh.h"

namespace psm {

//! Why a triangle takes no part in the analysis (Ok = it does).
enum class FaceStatus : std::uint8_t {
  Ok = 0,
  BadIndex,       //!< an index outside [0, #V)
  NonFinite,      //!< a vertex with a NaN/inf coordinate
  RepeatedIndex,  //!< two equal indices (a degenerate face by construction)
};

//! One undirected edge v0 < v1 of the usable faces.
struct TopoEdge {
  std::int32_t v0 = -1, v1 = -1;
  std::int32_t faces = 0;       //!< usable faces having this edge (1 = boundary, 2 = interior, > 2 = non-manifold)
  std::int32_t forward = 0;     //!< of those, faces traversing it v0 -> v1
  std::int32_t face_begin = 0;  //!< its faces are edge_faces[face_begin, face_begin + faces)
};

//! Per face-connected component (faces sharing an edge are connected).
struct TopoComponent {
  std::int64_t faces = 0, vertices = 0, edges = 0;
  std::int64_t boundary_edges = 0, non_manifold_edges = 0, inconsistent_orientation_edges = 0;
  std::int64_t non_manifold_vertices = 0;  //!< vertices with more than one fan inside this component
  bool closed() const { return boundary_edges == 0; }
  bool manifold() const { return non_manifold_edges == 0 && non_manifold_vertices == 0; }
  bool oriented() const { return inconsistent_orientation_edges == 0; }
  std::int64_t euler_characteristic() const { return vertices - edges + faces; }
  //! (2 - chi) / 2 for a closed, manifold, consistently oriented component; -1 otherwise.
  int genus() const;
};

struct SurfaceTopology {
  std::vector<FaceStatus> face_status;  //!< #F
  std::int64_t usable_faces = 0;
  std::int64_t bad_index_faces = 0, non_finite_faces = 0, repeated_index_faces = 0;
  std::int64_t non_finite_vertices = 0;

  std::vector<TopoEdge> edges;                          //!< sorted by (v0, v1)
  std::vector<std::int32_t> edge_faces;                 //!< faces of each edge, see TopoEdge::face_begin
  std::vector<std::array<std::int32_t, 3>> face_edges;  //!< #F: edge of (t[k], t[k+1]); -1 for unusable faces

  std::int64_t boundary_edges = 0;
  std::int64_t boundary_loops = 0;  //!< connected components of the graph of boundary edges
  std::int64_t non_manifold_edges = 0;
  std::int64_t inconsistent_orientation_edges = 0;  //!< two-face edges traversed twice in the same direction
  std::int64_t non_manifold_vertices = 0;           //!< vertices whose faces form more than one edge-connected fan
  std::int64_t unreferenced_vertices = 0;  //!< vertices no usable face uses (vertices of unusable faces included)
  std::int64_t duplicate_faces = 0;        //!< usable faces whose vertex set repeats an earlier face's (any order)

  std::vector<std::int32_t> face_component;  //!< #F, -1 for unusable faces
  std::vector<TopoComponent> components;     //!< largest first (by face count), ties by lowest face index
};

//! Builds the topology of `mesh` in O(F log F). Triangles with an out-of-range index, a non-finite vertex or a
//! repeated index are marked unusable and ignored by everything else. Never throws except std::bad_alloc.
SurfaceTopology analyze_topology(const SurfaceMesh& mesh);

}  // namespace psm
