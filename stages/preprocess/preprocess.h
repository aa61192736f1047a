#pragma once
// Preprocessing: crop to a region of interest around the seeds, isotropic trilinear resampling, edge-preserving
// smoothing (thesis 3.1). The result is the "work volume" the segmentation runs on, in the same LPS frame as the exam.
#include "pipeline/progress.h"
#include "pipeline/seeds.h"
#include "pipeline/volume.h"
#include "stages/preprocess/preprocess_options.h"

namespace psm {

//! Grid with the same direction and the same physical extent (outer voxel faces) as `in`, isotropic `spacing_mm`.
//! The size along each axis is round(extent / spacing), at least 1; the outer faces coincide exactly when the extent
//! is a multiple of the spacing. \throw InvalidInput when spacing_mm <= 0.
Grid isotropic_grid(const Grid& in, double spacing_mm);

//! Samples `in` at the voxel centres of `out` by trilinear interpolation (exact on linear fields inside the hull of
//! input voxel centres; clamped to the edge voxels outside it). Parallel over slices; cancellable.
Volume resample_trilinear(const Volume& in, const Grid& out, const Progress& progress = {});
//! As resample_trilinear with an explicit number of threads (0 = hardware concurrency); the result is bit-identical
//! for every thread count. For tests and benchmarks.
Volume resample_trilinear_with_threads(const Volume& in, const Grid& out, int threads, const Progress& progress = {});

//! The index box around the seeds' bounding box with `margin_mm` on each side, clipped to the grid.
//! \throw InvalidInput when there are no seeds or the box is empty (seeds outside the grid).
IndexBox seed_roi(const Grid& grid, const SeedSet& seeds, double margin_mm);

//! Grows `roi` to cover the organ around the seeds. A cheap organ estimate is computed per organ of `seeds`: a
//! 6-connected flood fill from the seeds over block means of the ROI (blocks of about 3 mm, at least 2 voxels, so noise
//! is averaged down; tiled from the ROI face on the R, A or I side of each axis, so the result does not depend on the
//! storage order), within the intensity window of the 5th-95th percentiles of the block means within 5 mm of the
//! organ's seeds, widened by 10 %. Every ROI face an estimate touches that is not a face of the exam moves out by
//! options.margin_mm (at least one voxel, clipped to the exam); this repeats at most options.max_growth_steps times.
//! `growth_steps` (optional) receives the number of growth steps taken. The estimate may leak into touching tissue of
//! similar intensity; the step limit bounds the cost of that.
IndexBox grow_roi_to_organ(const Volume& exam, const SeedSet& seeds, IndexBox roi, const CropOptions& options,
                           int* growth_steps = nullptr);

//! The grid of the sub-volume `box` of `grid`: same spacing and direction, origin at the box's first voxel.
Grid crop_grid(const Grid& grid, const IndexBox& box);

//! The sub-volume in `box`; its grid keeps spacing and direction, origin moves to the box's first voxel.
Volume crop(const Volume& in, const IndexBox& box);

struct SmoothReport {
  int iterations = 0;
  double time_step = 0.0;
  double conductance = 0.0;
  double mean_abs_change = 0.0;  //!< mean |smoothed - input| over the volume, in intensity units
};

//! Edge-preserving anisotropic diffusion in place, by options.method: psmesh's Perona-Malik diffusion
//! (diffuse_perona_malik), ITK's curvature or ITK's gradient anisotropic diffusion, or nothing.
//! \throw InvalidInput on a grid/voxel count mismatch or non-positive conductance/time step; Cancelled.
SmoothReport smooth_anisotropic(Volume& volume, const SmoothOptions& options, const Progress& progress = {});

//! Perona-Malik gradient anisotropic diffusion in place, without ITK: the model of ITK's
//! GradientAnisotropicDiffusionImageFilter with UseImageSpacing (face fluxes d exp(-|grad|^2 / K^2) with
//! K^2 = 2 conductance^2 <|grad u|^2>, the mean recomputed every iteration; zero-flux boundaries; time step
//! time_step_rel * min_spacing / 16). options.method is ignored. Parallel over slabs of k; cancellable between
//! iterations. \throw InvalidInput as smooth_anisotropic; Cancelled.
SmoothReport diffuse_perona_malik(Volume& volume, const SmoothOptions& options, const Progress& progress = {});
//! As diffuse_perona_malik with an explicit number of threads (0 = hardware concurrency); the result is bit-identical
//! for every thread count. For tests and benchmarks.
SmoothReport diffuse_perona_malik_with_threads(Volume& volume, const SmoothOptions& options, int threads,
                                               const Progress& progress = {});

struct PreprocessResult {
  Volume volume;            //!< cropped, isotropic, smoothed
  IndexBox roi_in_exam;     //!< the crop box on the exam's original grid
  int roi_growth_steps = 0;
  double spacing_mm = 0.0;  //!< isotropic spacing of `volume`
  SmoothReport smooth;
};

//! The whole preprocessing chain. Seeds must be inside the exam (ingest checks this).
PreprocessResult preprocess(const Exam& exam, const SeedSet& seeds, const PreprocessOptions& options,
                            const Progress& progress = {});

}  // namespace psm
