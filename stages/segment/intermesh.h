#pragma once
// Inter-mesh intersection (METHOD.md §3 step 7): after every mesh moved in an iteration (v -> v_new), a pair of
// vertices from different meshes "moved through each other" when
//   dot((v_new_i - v_new_j) / |.|, (v_i - v_j) / |.|) <= tau,   tau in [-1, 0]
// (a zero-length difference, i.e. coincident vertices, also counts). Both become static: restored to the position where
// they were first constrained, never search again, always positional constraints (the caller applies that; this module
// only detects). Contacts between meshes of different organs are also listed; they are handled identically.
//
// Search: with d0 = v_i - v_j, d1 = v_new_i - v_new_j and tau <= 0, the test implies |d0|^2 + |d1|^2 <= |d1 - d0|^2 <=
// (D_A + D_B)^2, where D_A, D_B are the largest displacements of the two meshes in this iteration. So only pairs with
// |d1| <= r = D_A + D_B (+ epsilon_mm) can pass: mesh pairs whose after-AABBs, grown by r, are disjoint are skipped,
// only A's vertices within r of B's AABB are queried, and B's are found in a hash grid of cell size r. The result is
// exactly that of testing all pairs.
#include <cstdint>
#include <span>
#include <vector>

#include "pipeline/geometry.h"

namespace psm {

//! One mesh's motion in the iteration; all spans #V of the same mesh (views: the caller owns the data).
struct MeshMotion {
  std::int32_t organ = 0;               //!< organ id; contacts between different organs are recorded
  std::span<const Vec3> before_lps_mm;  //!< v_i, positions at the start of the iteration (LPS, mm)
  std::span<const Vec3> after_lps_mm;   //!< v_new_i, positions after the time step
  //! Position each vertex is restored to when it becomes static ("where first constrained"); empty = before_lps_mm.
  std::span<const Vec3> first_constrained_lps_mm;
  //! Non-zero = already static (restored earlier): still an obstacle for other meshes, never reported again.
  //! Empty = none static.
  std::span<const std::uint8_t> is_static;
};

struct InterMeshOptions {
  double tau = 0.0;          //!< crossing threshold in [-1, 0]; 0 = the difference turned by 90 degrees or more
  double epsilon_mm = 1e-6;  //!< added to the derived search radius r (rounding margin), >= 0
  int threads = 0;           //!< 0 = hardware concurrency; the result is identical for any value
};

//! A vertex that became static, with the position it is restored to.
struct StaticVertex {
  std::int32_t vertex = -1;
  Vec3 position_lps_mm{0, 0, 0};
};

//! A crossing pair between meshes of different organs; mesh_a < mesh_b.
struct ContactPair {
  std::int32_t mesh_a = -1, vertex_a = -1, mesh_b = -1, vertex_b = -1;
  bool operator==(const ContactPair&) const = default;
};

struct InterMeshResult {
  std::vector<std::vector<StaticVertex>> newly_static;  //!< per mesh, sorted by vertex
  std::vector<ContactPair> contacts;                    //!< sorted lexicographically
  std::int64_t mesh_pairs_tested = 0;                   //!< mesh pairs whose grown AABBs overlap
  std::int64_t candidate_pairs = 0;                     //!< vertex pairs with |d1| <= r that got the dot test
  std::int64_t crossing_pairs = 0;                      //!< vertex pairs that passed it (not both already static)
  std::int64_t newly_static_count = 0;                  //!< sum of newly_static sizes
};

//! Detects the vertex pairs of different meshes that moved through each other (see the header comment). Pairs of two
//! already static vertices are skipped. Deterministic, independent of options.threads.
//! \throw psm::InvalidInput when tau is outside [-1, 0], epsilon_mm < 0, spans of one mesh differ in size, or a
//! position is not finite.
InterMeshResult detect_intermesh_crossings(const std::vector<MeshMotion>& meshes, const InterMeshOptions& options = {});

}  // namespace psm
