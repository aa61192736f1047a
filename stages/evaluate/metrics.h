#pragma once
// Segmentation accuracy against a reference mask, with the definitions of the SLIVER07 liver challenge (Heimann et
// al., IEEE TMI 28(8), 2009): volumetric overlap (Dice, Jaccard, VOE, RVD) and symmetric surface distances (ASSD,
// RMSSD, MaxSD) in physical millimetres, plus the challenge's 0-100 scores.
//
// Surface voxels of a mask are its object voxels with at least one of their 26 neighbours background or beyond the
// grid (26-neighbourhood, as psmesh's evaluation issue defines it and as plastimatch's boundary distances use;
// the SLIVER07 paper's wording may differ). The distance of a surface voxel to the other mask's surface is the exact Euclidean distance (mm,
// per-axis spacing; the direction matrix is orthonormal so it does not change distances) between voxel centres, from
// an exact separable squared distance transform (Felzenszwalb & Huttenlocher, Theory of Computing 8, 2012).
#include <cstdint>

#include "pipeline/volume.h"

namespace psm {

struct MetricOptions {
  int test_label = 0;       //!< object voxels of the test mask: value == test_label (1..255); 0 = any non-zero
  int reference_label = 0;  //!< same for the reference mask
  int threads = 0;          //!< distance-transform workers; 0 = hardware concurrency; results identical for any value
};

//! A = test, B = reference. Empty masks (no object voxel) are defined, not errors:
//!  - both empty: dice = jaccard = 1, voe = rvd = 0, all distances 0;
//!  - test empty only: dice = jaccard = 0, voe = 100, rvd = -100, distances +inf;
//!  - reference empty only: dice = jaccard = 0, voe = 100, rvd = +inf, distances +inf.
struct SegmentationMetrics {
  double dice = 0;         //!< 2|A n B| / (|A| + |B|)
  double jaccard = 0;      //!< |A n B| / |A u B|
  double voe_percent = 0;  //!< volumetric overlap error, 100 (1 - jaccard)
  double rvd_percent = 0;  //!< relative volume difference, 100 (|A| - |B|) / |B| (signed: > 0 over-segmentation)
  double assd_mm = 0;      //!< average symmetric surface distance: mean over both surface sets
  double rmssd_mm = 0;     //!< root mean square symmetric surface distance
  double max_sd_mm = 0;    //!< maximum symmetric surface distance (Hausdorff distance of the surface voxel sets)
  double volume_test_ml = 0, volume_reference_ml = 0;  //!< voxel count x voxel volume
  std::int64_t test_voxels = 0, reference_voxels = 0;  //!< object voxels
  std::int64_t test_surface_voxels = 0, reference_surface_voxels = 0;
};

//! Compares `test` with `reference` (see SegmentationMetrics). Cost: two distance transforms over the bounding box
//! of both surfaces, O(box voxels), parallel over image lines.
//! \pre both masks on the same grid: equal sizes, spacing, origin and direction within 1e-6 (mm, or absolute for the
//! direction cosines).
//! \throw psm::InvalidInput naming the mismatch when the grids differ, when a mask's voxel count does not match its
//! grid, or for labels outside 0..255 or threads < 0; psm::InvalidExam for an invalid grid (validate_grid).
SegmentationMetrics compare_masks(const Mask& test, const Mask& reference, const MetricOptions& options = {});

//! SLIVER07 scores, each 0..100: score = max(0, 100 - 25 |value| / reference), so a perfect segmentation gets 100
//! and the challenge's human inter-observer values (VOE 6.4 %, |RVD| 4.7 %, ASSD 1.0 mm, RMSSD 1.8 mm, MaxSD 19 mm)
//! get 75. A non-finite value (an empty mask) scores 0. total = mean of the five, the challenge's per-case score.
struct Sliver07Scores {
  double voe = 0, rvd = 0, assd = 0, rmssd = 0, max_sd = 0;
  double total = 0;
};
Sliver07Scores sliver07_scores(const SegmentationMetrics& metrics);

//! Surface voxels (1) of the object voxels of `mask` (label as in MetricOptions: 0 = any non-zero), others 0.
//! \throw psm::InvalidInput for a label outside 0..255 or a voxel count that does not match the grid.
Mask surface_voxels(const Mask& mask, int label = 0);

//! Exact squared Euclidean distance (mm^2) from every voxel centre to the nearest voxel centre with sites != 0, with
//! the grid's per-axis spacing; +inf everywhere when there is no site. Separable lower-envelope transform, O(voxels),
//! parallel over image lines with `threads` workers (0 = hardware concurrency); identical for any thread count.
//! \throw psm::InvalidInput for a voxel count that does not match the grid or threads < 0.
Image<double> squared_distance_transform_mm2(const Mask& sites, int threads = 0);

//! The same transform into `out`, whose storage is reused: repeated transforms on one grid allocate (and page in) no
//! new memory.
void squared_distance_transform_mm2(const Mask& sites, Image<double>& out, int threads = 0);

}  // namespace psm
