#pragma once
// Geometric measures of a triangle surface: area, signed volume (whole mesh and per component), degenerate faces,
// triangle angles, edge lengths and the location of the worst triangle. Works on any input: faces that
// surface_topology.h marks unusable are skipped.
#include <cstdint>
#include <vector>

#include "pipeline/mesh.h"
#include "stages/validate/surface_topology.h"

namespace psm {

struct SurfaceGeometry {
  double area_mm2 = 0.0;
  //! Signed volume by the divergence theorem, sum of det(a-o, b-o, c-o)/6 over usable faces (o = the centre of the
  //! bounding box, which only matters for open surfaces); > 0 for a closed surface oriented CCW from outside.
  double volume_mm3 = 0.0;
  std::vector<double> component_volume_mm3;  //!< per SurfaceTopology::components
  std::vector<double> component_area_mm2;    //!< per SurfaceTopology::components
  //! Usable faces that are exactly collinear (CGAL exact predicate) or whose area is below
  //! degenerate_area_rel * mean_edge_mm^2.
  std::int64_t degenerate_area_faces = 0;
  std::int32_t first_degenerate_face = -1;  //!< lowest index of such a face (or of a repeated-index face), -1 if none
  double min_angle_deg = 0.0, max_angle_deg = 0.0;                  //!< over usable faces; 0 when there are none
  std::int32_t min_angle_face = -1;                                 //!< the face holding min_angle_deg
  Vec3 min_angle_centroid_lps_mm{0, 0, 0};                          //!< its centroid
  double min_edge_mm = 0.0, mean_edge_mm = 0.0, max_edge_mm = 0.0;  //!< over the unique edges
  Vec3 bbox_min_lps_mm{0, 0, 0}, bbox_max_lps_mm{0, 0, 0};          //!< of the referenced finite vertices
};

//! Measures `mesh` given its topology (from analyze_topology of the same mesh). degenerate_area_rel >= 0 is the
//! near-zero area threshold relative to the squared mean edge length (0 = exact collinearity only).
SurfaceGeometry measure_geometry(const SurfaceMesh& mesh, const SurfaceTopology& topo, double degenerate_area_rel);

}  // namespace psm
