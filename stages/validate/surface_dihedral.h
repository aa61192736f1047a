#pragma once
// Dihedral angles of a triangle surface: per interior manifold edge the angle between its two face normals
// (0 deg = flat, 180 = folded back), and summaries to compare a subset of edges (e.g. a stitching seam) with the rest.
#include <cstdint>
#include <vector>

#include "pipeline/mesh.h"

namespace psm {

struct EdgeDihedral {
  std::int32_t v0 = -1, v1 = -1;  //!< v0 < v1
  double angle_deg = 0.0;         //!< angle between the unit normals of the edge's two faces, in [0, 180]
};

//! Every edge with exactly two faces that traverse it in opposite directions (consistently oriented), both faces of
//! non-zero area, sorted by (v0, v1). Faces with a bad index, a repeated index or a non-finite vertex are ignored.
std::vector<EdgeDihedral> edge_dihedral_angles(const SurfaceMesh& mesh);

//! The angle_deg values of edge_dihedral_angles(mesh), same order.
std::vector<double> dihedral_angles_deg(const SurfaceMesh& mesh);

struct ValueSummary {
  std::int64_t count = 0;
  double min = 0, mean = 0, p50 = 0, p90 = 0, p99 = 0, max = 0;  //!< percentiles by linear interpolation; 0 if empty
};

//! Summary of any list of values (e.g. angles in degrees).
ValueSummary summarize_values(std::vector<double> values);

struct DihedralComparison {
  ValueSummary subset;  //!< edges whose two end vertices are both in the subset
  ValueSummary rest;    //!< the other edges
};

//! Splits edge_dihedral_angles(mesh) by vertex_in_subset (#V flags; a missing flag counts as false) and summarises
//! both parts, e.g. the seam of a stitched surface against the rest.
DihedralComparison compare_dihedral_angles(const SurfaceMesh& mesh, const std::vector<bool>& vertex_in_subset);

}  // namespace psm
