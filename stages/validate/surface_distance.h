#pragma once
// Distances between triangle surfaces (LPS mm): points sampled on one surface, exact closest points on the triangles
// of the others (CGAL AABB tree, Epick kernel). Used e.g. for "Hausdorff distance to the partial meshes below one
// voxel".
#include <cstdint>
#include <vector>

#include "pipeline/mesh.h"

namespace psm {

struct SurfaceDistance {
  double max_mm = 0.0;           //!< largest distance over all samples
  double mean_mm = 0.0;          //!< area-weighted mean over `from` (midpoint rule on the sub-triangles)
  double rms_mm = 0.0;           //!< area-weighted root mean square
  Vec3 worst_lps_mm{0, 0, 0};    //!< the sample on `from` at max_mm
  Vec3 closest_lps_mm{0, 0, 0};  //!< its closest point on `to`
  std::int64_t samples = 0;      //!< points queried
};

//! One-sided distance from surface `from` to the union of the triangles of `to`. Samples: every vertex of a usable face
//! of `from` once, and per face with longest edge L a barycentric grid of n = ceil(L / sample_spacing_mm) steps per
//! edge (its nodes other than the corners for the max, its n^2 sub-triangle centroids for the max and for the
//! area-weighted mean and rms). Faces with
//! an out-of-range index or a non-finite vertex are skipped in both; exactly collinear faces of `to` too (their edges
//! belong to neighbours). Runs on all cores; the result does not depend on the thread count. Cost ~ samples * log F.
//! The samples that serve only the max are skipped on faces that cannot hold it (the distance is 1-Lipschitz: no
//! point of a face is farther than d(corner) + the longer edge at that corner), so max_mm is that of every sample;
//! `samples` counts the points queried.
//! \throw psm::InvalidInput when sample_spacing_mm is not finite and > 0, or `from` or `to` has no usable face.
SurfaceDistance surface_distance(const SurfaceMesh& from, const std::vector<SurfaceMesh>& to, double sample_spacing_mm);

//! surface_distance's max_mm, worst and closest points (the same samples and value) without the mean and rms (0):
//! a face is sampled only when its bound reaches the largest vertex distance. Several times faster where the
//! surfaces are far apart. \throw as surface_distance.
SurfaceDistance surface_distance_max(const SurfaceMesh& from, const std::vector<SurfaceMesh>& to,
                                     double sample_spacing_mm);

//! Symmetric Hausdorff distance between `a` and the union of `b`: the larger of surface_distance(a, b).max_mm and
//! surface_distance(b_i, {a}).max_mm over all b_i (same sampling; surface_distance_max). \throw as surface_distance.
double hausdorff_mm(const SurfaceMesh& a, const std::vector<SurfaceMesh>& b, double sample_spacing_mm);

}  // namespace psm
