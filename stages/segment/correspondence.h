#pragma once
// Correspondence search (METHOD.md §3 step 1): each vertex marches along its unit normal and takes the first feature
// point as its target, refined below the march step by bisection on the (binary) feature predicate. No feature within
// the search length = "solitary". Leaving the volume counts as reaching a feature (features.h: outside the hull of
// voxel centres is a feature), so an organ cut by the volume border stops at the border; such hits are flagged.
#include <vector>

#include "pipeline/volume.h"
#include "stages/segment/features.h"
#include "stages/segment/segment_options.h"

namespace psm {

enum class RayOutcome : std::uint8_t {
  Feature,  //!< first feature point within the search length
  Border,   //!< the ray left the volume (hull of voxel centres) before any feature: target on the border
  Solitary  //!< nothing within the search length: no target
};

struct RayHit {
  RayOutcome outcome = RayOutcome::Solitary;
  double distance_mm = 0.0;  //!< along the normal from the origin; 0 when solitary
  Vec3 target_lps{0, 0, 0};  //!< origin + distance * normal; the origin when solitary
  bool origin_is_feature = false;  //!< the origin itself was a feature point (target = origin, distance 0)
  bool has_target() const { return outcome != RayOutcome::Solitary; }
};

//! Marches from origin_lps along unit_normal (unit length, LPS) with options.step_mm (0 = half the smallest spacing)
//! to at most max_length_mm (the last sample is exactly at max_length_mm); the first feature sample is bracketed with
//! the previous non-feature one and bisected options.bisection_steps times; the target is the bracket's midpoint.
//! \throw psm::InvalidInput for a non-finite origin, a normal whose length is not 1 (+-1e-6), or a negative length.
RayHit search_along_normal(const FeatureModel& model, const Volume& volume, const Vec3& origin_lps,
                           const Vec3& unit_normal, double max_length_mm, const CorrespondenceOptions& options);

//! One voxel's length along `unit_dir` for edge localisation: sqrt(sum_i (acquisition_axes_mm[i] . unit_dir)^2), at
//! least the work grid's smallest spacing (that spacing alone when the axes are zero). See
//! CorrespondenceOptions::acquisition_axes_mm.
double edge_voxel_mm(const Grid& work_grid, const Vec3& unit_dir, const CorrespondenceOptions& options);

//! Edge localisation (CorrespondenceOptions::edge_refine_voxels): from `inside_lps` (a point on the organ side of a
//! window exit) along `unit_dir`, the profile is sampled up to R = edge_refine_voxels * edge_voxel_mm; with I_in the
//! organ's mean intensity (organ_reference_intensity) and I_out the sample farthest from it, the result is the first
//! point where the profile crosses (I_in + I_out) / 2, bisected; `inside_lps` itself when there is no crossing or R = 0.
//! Unless edge_refine_bright, a profile whose I_out lies above the organ's intensity range (organ_intensity_range)
//! is not refined either: the hit stays at `inside_lps`.
Vec3 refine_edge(const FeatureModel& model, const Volume& volume, const Vec3& inside_lps, const Vec3& unit_dir,
                 const CorrespondenceOptions& options);

//! search_along_normal for every (origins[i], normals[i]); parallel over contiguous vertex blocks with std::thread,
//! bit-identical for any thread count (rays are independent). \throw psm::InvalidInput when the sizes differ.
std::vector<RayHit> search_all(const FeatureModel& model, const Volume& volume, const std::vector<Vec3>& origins_lps,
                               const std::vector<Vec3>& unit_normals, double max_length_mm,
                               const CorrespondenceOptions& options);

//! The noise of the step-edge test inside the organ (FeatureModel::step_noise): along 64 fixed directions from each
//! seed centre, the differences between the mean of step_edge_voxels of samples ahead of a point and of the block
//! behind it, at every point whose blocks stay inside the seed sphere (model.sphere_radius_mm); returns their
//! interquartile range / 1.349 (0 when fewer than 16 differences fit). Deterministic.
double measure_step_noise(const FeatureModel& model, const Volume& volume, const CorrespondenceOptions& options);

//! Search length of iteration `iteration` (0-based), in mm; see SearchScheduleOptions. \throw psm::InvalidInput when
//! iteration < 0.
double search_length_mm(const Grid& grid, int iteration, const SearchScheduleOptions& options);

}  // namespace psm
