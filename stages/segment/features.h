#pragma once
// Feature voxels (METHOD.md §2): pluggable, combinable predicates deciding whether an LPS point of the work volume lies
// on or beyond the organ boundary. fit_feature_model() learns the predicates' parameters from the seed spheres once;
// is_feature() then evaluates them at any continuous point (trilinear). Points outside the hull of voxel centres are
// always features, so a mesh stops at the volume border (an organ cut by the border ends there).
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/volume.h"
#include "stages/segment/segment_options.h"

namespace psm {

enum class FeatureKind : std::uint8_t { Window = 1, Percentile = 2, Gradient = 4, Gmm = 8 };
const char* feature_kind_name(FeatureKind kind);

struct IntensityWindow {
  double lo = 0.0;  //!< inclusive
  double hi = 0.0;  //!< inclusive
  bool contains(double v) const { return v >= lo && v <= hi; }
};

struct GmmComponent {
  double weight = 0.0;
  double mean = 0.0;
  double variance = 0.0;
};

//! Result of fit_gmm(): the mixture and how EM went.
struct GmmFit {
  std::vector<GmmComponent> components;  //!< sorted by mean
  double log_likelihood = 0.0;           //!< total, natural log, over the samples used
  int iterations = 0;
  bool converged = false;
  std::size_t sample_count = 0;
};

//! Intensity statistics of one seed sphere.
struct SeedSphereStats {
  Vec3 centre_lps{0, 0, 0};
  std::size_t voxel_count = 0;
  double min = 0.0, max = 0.0, mean = 0.0, stddev = 0.0;
};

//! Everything the predicates need, fitted once per exam. Plain data; copy freely.
struct FeatureModel {
  std::vector<FeatureKind> kinds;  //!< enabled predicates, in the order Window, Percentile, Gradient, Gmm
  FeatureCombine combine = FeatureCombine::Any;
  double sphere_radius_mm = 0.0;
  std::vector<SeedSphereStats> seeds;
  IntensityWindow window;          //!< thesis min/max, union over the spheres
  IntensityWindow percentile;      //!< widened percentile window of the pooled in-sphere voxels
  double in_sphere_spread = 0.0;   //!< p_hi - p_lo of the pooled in-sphere voxels
  double organ_sigma = 0.0;        //!< robust in-sphere standard deviation: interquartile range / 1.349
  //! Noise of the step-edge test's statistic inside the organ: the robust standard deviation of (mean of a block ahead
  //! - mean of the block behind) along rays in the seed spheres (see measure_step_noise in correspondence.h); 0 = not
  //! measured (the test then uses organ_sigma).
  double step_noise = 0.0;
  double gradient_threshold_per_mm = 0.0;
  GmmFit gmm;                      //!< empty unless Gmm is enabled
  std::vector<int> gmm_organ;      //!< indices into gmm.components forming the organ class
  std::vector<double> gmm_organ_share;  //!< per component: share of the in-sphere responsibilities
  double gmm_posterior_min = 0.5;
};

//! Fits the enabled predicates from the seed spheres (balls of sphere_radius_mm around each LPS centre; voxels whose
//! centres lie inside). \throw psm::ConfigError when no predicate is enabled or percentiles are inverted;
//! psm::InvalidInput for an empty volume, no seeds or a non-positive radius; psm::InvalidSeeds when a seed is outside
//! the volume or its sphere holds no voxel centre.
FeatureModel fit_feature_model(const Volume& volume, const std::vector<Vec3>& seed_centres_lps,
                               double sphere_radius_mm, const FeatureOptions& options);

//! EM for a 1-D Gaussian mixture of k components; deterministic (quantile initialisation, fixed summation order).
//! \throw psm::InvalidInput when samples is empty or k < 1.
GmmFit fit_gmm(const std::vector<double>& samples, int k, const FeatureOptions& options);

//! Bit mask of the FeatureKind predicates that fire at a continuous voxel index (all enabled bits when outside the
//! hull of voxel centres). Diagnostic companion of is_feature().
std::uint8_t feature_votes_index(const FeatureModel& model, const Volume& volume, const Vec3& ijk);

//! Combined predicate at a continuous voxel index / an LPS point (see the header comment for the border rule).
bool is_feature_index(const FeatureModel& model, const Volume& volume, const Vec3& ijk);
bool is_feature(const FeatureModel& model, const Volume& volume, const Vec3& lps);

//! Batch variant: one byte per point (1 = feature).
std::vector<std::uint8_t> classify_points(const FeatureModel& model, const Volume& volume,
                                          const std::vector<Vec3>& points_lps);

//! The organ's intensity range [lo, hi] as the predicates see it: the percentile window when enabled, else the
//! min/max window when enabled, else the pooled in-sphere [min, max].
IntensityWindow organ_intensity_range(const FeatureModel& model);

//! Mean intensity of the voxels inside the seed spheres (pooled).
double organ_reference_intensity(const FeatureModel& model);

//! Organ-class posterior of the GMM at an intensity (1 when the GMM is not fitted).
double gmm_organ_posterior(const FeatureModel& model, double intensity);

//! One-line human summary ("window[-12, 140] OR gradient>31.2/mm") and a JSON record for report.json.
std::string describe(const FeatureModel& model);
nlohmann::json to_json(const FeatureModel& model);

}  // namespace psm
