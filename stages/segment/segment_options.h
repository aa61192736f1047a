#pragma once
// Options of the segment stage's feature predicates (METHOD.md §2) and correspondence search (§3 step 1). Each struct
// lists its fields once in params(); defaults follow the thesis (window only) unless a comment says otherwise.
#include <vector>

#include "pipeline/params.h"

namespace psm {

//! How the enabled predicates are combined: Any = OR (a point is a feature if any predicate fires), All = AND.
enum class FeatureCombine { Any, All };

struct FeatureOptions {
  // Which predicates are enabled (at least one). The thesis default is the min/max window alone.
  bool window = true;       //!< (a) thesis window: outside [min, max] of the in-sphere intensities
  bool percentile = false;  //!< (b) robust window: outside [p_lo, p_hi] of the in-sphere intensities, widened
  bool gradient = false;    //!< (c) gradient magnitude above a threshold
  bool gmm = false;         //!< (d) Gaussian mixture: posterior of the organ class below gmm_posterior_min
  FeatureCombine combine = FeatureCombine::Any;

  //! Percentile window bounds, in percent of the pooled in-sphere voxels.
  double percentile_lo = 2.0;
  double percentile_hi = 98.0;
  //! Each side of the percentile window is widened by this fraction of (p_hi - p_lo).
  double percentile_margin_rel = 0.25;

  //! Gradient threshold per mm, relative to the in-sphere spread (p_hi - p_lo of the in-sphere intensities):
  //! threshold = max(gradient_threshold_rel * spread, gradient_floor_per_mm) intensity units per mm.
  double gradient_threshold_rel = 1.0;
  double gradient_floor_per_mm = 0.0;

  //! GMM: number of components, fitted on the voxels within gmm_neighbourhood_rel * sphere radius of any seed.
  int gmm_components = 2;
  double gmm_neighbourhood_rel = 3.0;
  int gmm_max_iterations = 200;
  //! EM stops when the mean per-sample log-likelihood improves by less than this (nats).
  double gmm_tolerance = 1e-8;
  //! Variances are floored at this fraction of the sample variance (relative only: a * I + b fits as I does).
  double gmm_variance_floor_rel = 1e-4;
  //! EM runs on at most this many samples (a deterministic regular subsample when there are more).
  int gmm_max_samples = 250000;
  //! Organ class = the component with the largest share of the in-sphere voxels' responsibilities, plus every other
  //! component whose share reaches this (1 = the dominant component only; lower it to let e.g. vessels that the seed
  //! spheres touch count as organ).
  double gmm_organ_share_min = 1.0;
  //! A point is a GMM feature when the organ class' posterior is below this.
  double gmm_posterior_min = 0.5;

  std::vector<Param> params() {
    return {flag("window", window, "thesis window: outside the in-sphere [min, max] is a feature"),
            flag("percentile", percentile, "robust window: outside the widened in-sphere percentile range"),
            flag("gradient", gradient, "gradient magnitude above a threshold is a feature"),
            flag("gmm", gmm, "Gaussian mixture (EM): organ-class posterior below gmm_posterior_min is a feature"),
            choice("combine", combine, {{FeatureCombine::Any, "any"}, {FeatureCombine::All, "all"}},
                   "combine the enabled predicates with OR (any) or AND (all)"),
            real("percentile_lo", percentile_lo, 0.0, 50.0, "%", "lower percentile of the robust window"),
            real("percentile_hi", percentile_hi, 50.0, 100.0, "%", "upper percentile of the robust window"),
            real("percentile_margin_rel", percentile_margin_rel, 0.0, 10.0, "",
                 "widening of each side of the robust window, fraction of its width"),
            real("gradient_threshold_rel", gradient_threshold_rel, 0.0, 100.0, "1/mm",
                 "gradient threshold per mm relative to the in-sphere percentile spread"),
            real("gradient_floor_per_mm", gradient_floor_per_mm, 0.0, 1e6, "intensity/mm",
                 "absolute lower bound of the gradient threshold"),
            integer("gmm_components", gmm_components, 1, 8, "", "Gaussian components"),
            real("gmm_neighbourhood_rel", gmm_neighbourhood_rel, 1.0, 20.0, "",
                 "GMM sample ball radius relative to the sphere radius"),
            integer("gmm_max_iterations", gmm_max_iterations, 1, 10000, "", "EM iterations at most"),
            real("gmm_tolerance", gmm_tolerance, 0.0, 1.0, "nats", "EM stop: mean log-likelihood gain below this"),
            real("gmm_variance_floor_rel", gmm_variance_floor_rel, 1e-12, 1.0, "",
                 "variance floor, fraction of the sample variance"),
            integer("gmm_max_samples", gmm_max_samples, 100, 100000000, "", "EM sample cap (regular subsample)"),
            real("gmm_organ_share_min", gmm_organ_share_min, 0.0, 1.0, "",
                 "extra components joining the organ class need this share of the in-sphere voxels"),
            real("gmm_posterior_min", gmm_posterior_min, 0.0, 1.0, "", "organ posterior below this is a feature")};
  }
};

struct CorrespondenceOptions {
  //! March step along the normal; 0 = half the smallest voxel spacing.
  double step_mm = 0.0;
  //! Bisection steps refining the first feature sample (each halves the bracket; 10 gives step/1024).
  int bisection_steps = 10;
  //! psmesh addition for bright structures inside an organ (contrast-filled vessels in CT, bright spots in MR): when
  //! the first run of feature samples along a ray is "bright" (every sample at or above the organ's lower intensity
  //! bound, at least one above its upper bound: see organ_intensity_range in features.h), no longer than
  //! skip_bright_mm and followed by at least resume_mm of non-feature samples, the ray passes it and searches on.
  //! 0 = off (the thesis: the first feature is the target; segment.features_profile=thesis sets 0).
  double skip_bright_mm = 12.0;
  //! psmesh addition against noise: a feature sample counts only when the samples following it along the ray stay
  //! features for persist_voxels (x the smallest spacing); shorter runs are speckle inside the organ and the ray
  //! marches on. 0 = off (the thesis: any feature sample stops the ray).
  double persist_voxels = 1.5;
  //! psmesh addition: the feature predicates fire where the intensity leaves the organ's window, which lies inside
  //! the blurred edge (about a voxel short of the 50 % partial-volume surface a ground truth marks). With this > 0 a
  //! hit moves on along the ray to where the profile crosses half-way between the organ's mean intensity and the
  //! most different value within edge_refine_voxels beyond the hit (see refine_edge). 0 = off (the thesis).
  double edge_refine_voxels = 2.0;
  //! Whether the edge refinement also moves on toward a neighbour brighter than the organ's upper bound (bone,
  //! contrast-filled vessels, fluid). Off: when the sample farthest from the organ's mean within the range is above
  //! that bound, the hit stays at the window exit, because a thin layer between the organ and the bright structure
  //! (body-wall muscle on a rib) puts the half-way crossing inside the layer, or beyond it.
  bool edge_refine_bright = false;
  //! The voxel of the acquisition (the exam before resampling to the work grid) as three LPS axis vectors, each the
  //! unit axis times its spacing (direction column x spacing_mm). With them the edge_refine_voxels range along a unit
  //! direction n is counted in acquisition voxels, sqrt(sum_i (axis_i . n)^2): an edge blurred over a 2.5 mm slice
  //! is refined over 2.5 mm steps along the slice normal, 0.9 mm ones in-plane; never less than the work grid's
  //! smallest spacing. All zero (the default of a bare CorrespondenceOptions) = the work grid's smallest spacing in
  //! every direction. Set by the segment stage from the exam's grid, so it is no parameter.
  std::array<Vec3, 3> acquisition_axes_mm{};
  double resume_mm = 3.0;
  //! psmesh addition: edge evidence along the ray for boundaries the intensity window cannot see (a neighbour whose
  //! intensity differs from the organ's by a few noise levels, e.g. liver against body-wall muscle). At every
  //! non-feature sample the mean of the step_edge_voxels behind it and of the step_edge_voxels ahead of it (twice,
  //! for two consecutive blocks ahead) are compared with the organ's mean intensity; when both blocks ahead lie
  //! farther from it than the block behind by at least step_edge_sigmas robust in-sphere standard deviations
  //! (FeatureModel::organ_sigma), the ray stops between the blocks. Blocks holding a sample brighter than the organ's
  //! upper bound (a vessel: left to bright-run skipping) do not count. 0 = off (the thesis).
  double step_edge_sigmas = 3.0;
  double step_edge_voxels = 2.0;
  //! Worker threads of search_all; 0 = std::thread::hardware_concurrency(). Results do not depend on it.
  int threads = 0;

  //! (threads is set by the segment stage from segment.iteration.threads, so it is no parameter of its own)
  std::vector<Param> params() {
    return {real("step_mm", step_mm, 0.0, 100.0, "mm", "ray march step; 0 = half the smallest voxel spacing"),
            integer("bisection_steps", bisection_steps, 0, 60, "", "bisection refinements of the first hit"),
            real("skip_bright_mm", skip_bright_mm, 0.0, 1000.0, "mm",
                 "rays pass bright feature runs up to this long (vessels inside the organ); 0 = off"),
            real("persist_voxels", persist_voxels, 0.0, 100.0, "voxels",
                 "a feature must persist this far along the ray to stop it (speckle is passed); 0 = off"),
            real("edge_refine_voxels", edge_refine_voxels, 0.0, 20.0, "voxels",
                 "move hits to the half-way crossing of the edge profile within this far; 0 = off"),
            flag("edge_refine_bright", edge_refine_bright,
                 "edge refinement also moves toward neighbours brighter than the organ's window"),
            real("resume_mm", resume_mm, 0.0, 1000.0, "mm",
                 "non-feature length needed after a bright run for the ray to pass it"),
            real("step_edge_sigmas", step_edge_sigmas, 0.0, 100.0, "",
                 "rays stop at an intensity step away from the organ mean of this many organ sigmas; 0 = off"),
            real("step_edge_voxels", step_edge_voxels, 0.25, 20.0, "voxels",
                 "length of each block averaged by the step-edge test")};
  }
};

//! Search length of iteration k (METHOD.md §3.1): L_k = max(L_0 * decay^k, floor_voxels * smallest spacing), with
//! L_0 = initial_rel * the largest extent of the volume (0.5 = "half the volume width", the thesis).
struct SearchScheduleOptions {
  double initial_rel = 0.5;
  double decay = 0.9;
  double floor_voxels = 3.0;

  std::vector<Param> params() {
    return {real("initial_rel", initial_rel, 0.0, 2.0, "", "initial search length, fraction of the largest extent"),
            real("decay", decay, 0.0, 1.0, "", "geometric decay of the search length per iteration"),
            real("floor_voxels", floor_voxels, 0.0, 1000.0, "voxels", "smallest search length")};
  }
};

}  // namespace psm
