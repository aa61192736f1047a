#pragma once
// The gap between the touching partial meshes of one organ. Static vertices freeze where two meshes meet, a little
// short of each other, so any single surface of the organ also encloses the gap between them: its volume is the
// reference for how much volume assembling adds (report.json: contact_gap_ml, volume_vs_parts_and_gap_pct).
#include <cstdint>
#include <vector>

#include "stages/assemble/assemble_options.h"

namespace psm {

struct ContactGap {
  //! Over the static vertices of every mesh: the vertex's area (a third of its faces') times its distance to the
  //! nearest other mesh of the organ, halved (both sides of a contact count the same gap).
  double volume_mm3 = 0.0;
  double median_mm = 0.0;  //!< median distance of a static vertex to the nearest other mesh (0 without statics)
  double max_mm = 0.0;     //!< largest such distance
  std::int64_t static_vertices = 0;
};

//! A static vertex's closest point on the other meshes of its organ.
struct ClosestOnOther {
  double distance_mm = -1.0;  //!< -1: not a static vertex, or no other mesh
  Vec3 point_lps_mm{0, 0, 0};
};

//! Per mesh and vertex (#V each), the exact closest point of every static vertex on the triangles of the other meshes
//! (CGAL AABB tree). \throw psm::InvalidInput when a mesh's flags or indices do not fit its vertices.
std::vector<std::vector<ClosestOnOther>> closest_on_other_meshes(const std::vector<PartialMesh>& meshes);

//! Per vertex of `from` (#V), the exact closest point of every static vertex on the triangles of `targets` (their
//! static flags are not read; CGAL AABB tree); distance -1 where none. \throw psm::InvalidInput as above.
std::vector<ClosestOnOther> closest_on_meshes(const PartialMesh& from, const std::vector<PartialMesh>& targets);

//! The same for several meshes against one set of targets (one tree): per mesh of `from`, per vertex.
std::vector<std::vector<ClosestOnOther>> closest_on_meshes(const std::vector<PartialMesh>& from,
                                                           const std::vector<PartialMesh>& targets);

//! The contact gap of `meshes` (exact closest points on the other meshes' triangles, CGAL AABB tree). A single mesh,
//! or meshes without static vertices, have none. \throw psm::InvalidInput when a mesh's flags or indices do not fit
//! its vertices.
ContactGap contact_gap(const std::vector<PartialMesh>& meshes);

}  // namespace psm
