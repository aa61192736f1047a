#pragma once
// Contact closing (psmesh addition, not in the thesis). Static contact vertices freeze where two meshes met, which is
// up to one step limit short of each other: both meshes are set back to where they were before the step that would
// have crossed, and with the step limit at 0.1 of the mesh radius the five real livers' static vertices ended a median
// 1.8-2.8 mm and up to 25 mm from the other meshes. The assemble stage then has to bridge those gaps. Each iteration,
// every static vertex moves toward the nearest point of the other meshes of its organ by `share` of the gap above
// `gap_mm` (both sides move, so the gap shrinks by about twice that), at most `max_step_mm`. The moves are proposals:
// the caller's Laplacian solve carries the neighbours along and the iteration's intersection guard sets back any move
// that would make triangles meet.
#include <array>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "pipeline/geometry.h"

namespace psm {

//! One mesh; all meshes share the triangle list's topology rules (closed, indices into positions). Views only.
struct ClosingMesh {
  std::int32_t organ = 0;
  std::span<const std::array<std::int32_t, 3>> triangles;
  std::span<const Vec3> positions_lps_mm;
  std::span<const std::uint8_t> is_static;  //!< #V; non-zero = a static contact vertex (the ones that move)
};

struct ContactClosingOptions {
  double gap_mm = 0.0;       //!< the gap left between the two sides, >= 0
  double max_step_mm = 0.0;  //!< largest move of one vertex per call, > 0
  double share = 0.25;       //!< share of the gap above gap_mm a vertex moves per call, (0, 0.5]; 0.5 overshot
  double reach_mm = 0.0;     //!< static vertices with no other mesh of the organ within this distance stay, > 0
  int threads = 0;           //!< 0 = all cores; the result does not depend on it
};

struct ClosingMove {
  std::int32_t vertex = -1;
  Vec3 position_lps_mm{0, 0, 0};  //!< proposed new position
};

struct ContactClosingResult {
  std::vector<std::vector<ClosingMove>> moves;  //!< per mesh, sorted by vertex; only vertices that move
  std::int64_t static_vertices = 0;             //!< static vertices looked at
  std::int64_t out_of_reach = 0;                //!< of which no other mesh of the organ within reach_mm
  std::int64_t moved = 0;                       //!< sum of moves' sizes
  double mean_gap_mm = 0.0;                     //!< mean distance to the other meshes of the ones within reach
};

//! Nearest point of the other meshes of a vertex's organ.
struct NearestOnOther {
  std::int32_t mesh = -1;  //!< -1 = no other mesh of the organ within reach (distance_mm infinite)
  double distance_mm = std::numeric_limits<double>::infinity();
  Vec3 point_lps_mm{0, 0, 0};
};

//! Per mesh and vertex, the nearest point of the other meshes of the same organ within reach_mm: through the nearest
//! vertex of another mesh of the organ (hash grid, ring search), then the closest point over that vertex's triangles
//! (so it can miss a nearer face not incident to that vertex). Only static vertices are queried when statics_only (the
//! others are left at mesh -1). Deterministic, independent of threads. \throw psm::InvalidInput on reach_mm <= 0,
//! spans of one mesh of different sizes, an index out of range or a non-finite position.
std::vector<std::vector<NearestOnOther>> nearest_on_other_meshes(const std::vector<ClosingMesh>& meshes,
                                                                 double reach_mm, bool statics_only, int threads = 0);

//! Proposes the moves described above, from nearest_on_other_meshes. Deterministic, independent of options.threads.
//! \throw psm::InvalidInput on bad options, spans of one mesh of different sizes or an index out of range.
ContactClosingResult close_contact_gaps(const std::vector<ClosingMesh>& meshes, const ContactClosingOptions& options);

//! Closest point to p on triangle (a, b, c) (Ericson, Real-Time Collision Detection 5.1.5).
Vec3 closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);

}  // namespace psm
