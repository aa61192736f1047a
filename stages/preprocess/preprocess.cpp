// The preprocessing chain: region of interest on the exam's grid, isotropic resampling of that region, smoothing.
#include "stages/preprocess/preprocess.h"

#include <algorithm>
#include <cmath>

#include "pipeline/errors.h"

namespace psm {

namespace {

bool is_isotropic_at(const Grid& g, double spacing_mm) {
  for (int a = 0; a < 3; ++a)
    if (std::abs(g.spacing_mm[a] - spacing_mm) > 1e-6 * spacing_mm) return false;
  return true;
}

// Rough costs per voxel, in units of one trilinear sample (measured with bench/bench_preprocess on 2 cores).
constexpr double kCostRoiPerVoxel = 0.15;             // block averaging of the ROI, per growth pass
constexpr double kCostCopyPerVoxel = 0.1;             // crop without resampling
constexpr double kCostItkSmoothPerVoxelIter = 8.0;    // one iteration of ITK's curvature/gradient diffusion
constexpr double kCostPeronaMalikPerVoxelIter = 0.6;  // one iteration of diffuse_perona_malik (~1/13 of ITK)

}  // namespace

PreprocessResult preprocess(const Exam& exam, const SeedSet& seeds, const PreprocessOptions& options,
                            const Progress& progress) {
  const Volume& image = exam.image;
  validate_grid(image.grid, "preprocess");
  if (image.voxels.size() != static_cast<std::size_t>(image.grid.voxel_count()))
    throw InvalidInput("preprocess: exam has " + std::to_string(image.voxels.size()) + " voxels, its grid needs " +
                       std::to_string(image.grid.voxel_count()));
  progress.check_cancel();
  PreprocessResult result;

  // Weights of the three steps, from the seeds' box before growth (growth is rarely large).
  IndexBox roi{{0, 0, 0}, image.grid.size};
  if (options.crop.enabled) roi = seed_roi(image.grid, seeds, options.crop.margin_mm);
  const double target =
      options.resample.target_spacing_mm > 0.0 ? options.resample.target_spacing_mm : image.grid.min_spacing_mm();
  const bool resample = options.resample.enabled && !is_isotropic_at(image.grid, target);
  auto out_voxels = [&](const IndexBox& box) {
    const Grid g = crop_grid(image.grid, box);
    return static_cast<double>(resample ? isotropic_grid(g, target).voxel_count() : g.voxel_count());
  };
  const double in_estimate = static_cast<double>(crop_grid(image.grid, roi).voxel_count());
  const double out_estimate = out_voxels(roi);
  const bool smoothing = options.smooth.method != SmoothMethod::None && options.smooth.iterations > 0;
  const double w_roi = options.crop.enabled ? kCostRoiPerVoxel * in_estimate * 2.0 : 0.0;
  const double w_resample = resample ? out_estimate : kCostCopyPerVoxel * in_estimate;
  const double smooth_cost =
      options.smooth.method == SmoothMethod::PeronaMalik ? kCostPeronaMalikPerVoxelIter : kCostItkSmoothPerVoxelIter;
  const double w_smooth = smoothing ? smooth_cost * options.smooth.iterations * out_estimate : 0.0;
  const double total = w_roi + w_resample + w_smooth;
  const double f1 = w_roi / total, f2 = (w_roi + w_resample) / total;

  // 1. Region of interest on the exam's own grid.
  if (options.crop.enabled) roi = grow_roi_to_organ(image, seeds, roi, options.crop, &result.roi_growth_steps);
  result.roi_in_exam = roi;
  progress.report(f1);
  progress.check_cancel();

  // 2. Isotropic resampling of the ROI only. The output grid has the crop's outer box; sampling the exam itself
  //    (rather than a cropped copy) saves the copy and gives true neighbours at the ROI's border.
  const Grid roi_grid = crop_grid(image.grid, roi);
  if (resample) {
    result.volume = resample_trilinear(image, isotropic_grid(roi_grid, target), progress.sub(f1, f2));
    result.spacing_mm = target;
  } else {
    result.volume = crop(image, roi);
    result.spacing_mm = roi_grid.min_spacing_mm();  // the isotropic spacing when the exam already is isotropic
  }
  progress.report(f2);
  progress.check_cancel();

  // 3. Edge-preserving smoothing.
  result.smooth = smooth_anisotropic(result.volume, options.smooth, progress.sub(f2, 1.0));
  progress.report(1.0);
  return result;
}

}  // namespace psm
