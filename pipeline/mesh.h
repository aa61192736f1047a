#pragma once
// Mesh data model: plain arrays in LPS millimetres. Algorithms that need half-edge connectivity build OpenMesh/CGAL
// structures internally and hand back these types.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/geometry.h"

namespace psm {

//! Closed or open triangle surface; triangles are counter-clockwise seen from outside (outward normals).
struct SurfaceMesh {
  std::string organ;
  std::vector<Vec3> vertices_lps_mm;
  std::vector<std::array<std::int32_t, 3>> triangles;
};

//! Linear tetrahedra; positive orientation: dot(cross(b-a, c-a), d-a) > 0.
struct TetMesh {
  std::vector<Vec3> vertices_lps_mm;
  std::vector<std::array<std::int32_t, 4>> tets;
  std::vector<std::int32_t> region;  //!< per tet: index into organs
  std::vector<std::string> organs;
};

}  // namespace psm
