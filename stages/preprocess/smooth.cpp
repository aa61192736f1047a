// Edge-preserving smoothing with ITK's anisotropic diffusion filters (thesis 3.1). ITK translation unit: no Eigen.
#include <itkCommand.h>
#include <itkCurvatureAnisotropicDiffusionImageFilter.h>
#include <itkGradientAnisotropicDiffusionImageFilter.h>
#include <itkImage.h>
#include <itkImportImageFilter.h>

#include <algorithm>
#include <cmath>
#include <thread>

#include "pipeline/errors.h"
#include "stages/preprocess/preprocess.h"

namespace psm {

namespace {

using ItkImage = itk::Image<float, 3>;

//! Wraps the volume's buffer as an ITK image (no copy; the volume must outlive the returned importer's use).
itk::ImportImageFilter<float, 3>::Pointer wrap(Volume& volume) {
  using Importer = itk::ImportImageFilter<float, 3>;
  auto importer = Importer::New();
  const Grid& g = volume.grid;
  Importer::SizeType size;
  Importer::IndexType start;
  double origin[3], spacing[3];
  Importer::DirectionType direction;
  for (unsigned a = 0; a < 3; ++a) {
    size[a] = static_cast<itk::SizeValueType>(g.size[a]);
    start[a] = 0;
    origin[a] = g.origin_mm[a];
    spacing[a] = g.spacing_mm[a];
    for (unsigned c = 0; c < 3; ++c) direction(a, c) = g.direction[a][c];
  }
  Importer::RegionType region;
  region.SetIndex(start);
  region.SetSize(size);
  importer->SetRegion(region);
  importer->SetOrigin(origin);
  importer->SetSpacing(spacing);
  importer->SetDirection(direction);
  importer->SetImportPointer(volume.voxels.data(), volume.voxels.size(), /*LetImportManageMemory=*/false);
  return importer;
}

template <class Filter>
SmoothReport run(Volume& volume, const SmoothOptions& options, const Progress& progress) {
  SmoothReport report;
  report.iterations = options.iterations;
  report.conductance = options.conductance;
  // ITK warns (and diverges) above min_spacing / 2^(dim+1) when UseImageSpacing is on (the default).
  const double stable = volume.grid.min_spacing_mm() / std::pow(2.0, 3.0 + 1.0);
  report.time_step = std::clamp(options.time_step_rel, 0.0, 1.0) * stable;

  auto importer = wrap(volume);
  auto filter = Filter::New();
  filter->SetInput(importer->GetOutput());
  filter->SetNumberOfIterations(static_cast<unsigned>(options.iterations));
  filter->SetConductanceParameter(options.conductance);
  filter->SetTimeStep(report.time_step);
  filter->SetUseImageSpacing(true);
  filter->SetNumberOfWorkUnits(std::max(1u, std::thread::hardware_concurrency()));
  Filter* raw = filter.GetPointer();
  filter->AddObserver(itk::ProgressEvent(), [raw, &progress](const itk::EventObject&) {
    progress.report(raw->GetProgress());
    if (progress.cancelled()) raw->AbortGenerateDataOn();
  });
  try {
    filter->Update();
  } catch (const itk::ProcessAborted&) {
    progress.check_cancel();
    throw Cancelled("smooth_anisotropic: aborted");
  } catch (const itk::ExceptionObject& e) {
    throw InternalError(std::string("smooth_anisotropic: ITK diffusion filter failed: ") + e.GetDescription());
  }
  progress.check_cancel();

  const ItkImage* out = filter->GetOutput();
  const float* src = out->GetBufferPointer();
  const std::size_t n = volume.voxels.size();
  if (out->GetBufferedRegion().GetNumberOfPixels() != n)
    throw InternalError("smooth_anisotropic: ITK output has an unexpected size");
  double change = 0.0;
  for (std::size_t v = 0; v < n; ++v) {
    change += std::abs(static_cast<double>(src[v]) - static_cast<double>(volume.voxels[v]));
    volume.voxels[v] = src[v];
  }
  report.mean_abs_change = n > 0 ? change / static_cast<double>(n) : 0.0;
  progress.report(1.0);
  return report;
}

}  // namespace

SmoothReport smooth_anisotropic(Volume& volume, const SmoothOptions& options, const Progress& progress) {
  progress.check_cancel();
  if (options.method == SmoothMethod::None || options.iterations <= 0) {
    progress.report(1.0);
    return SmoothReport{};
  }
  validate_grid(volume.grid, "smooth_anisotropic");
  if (volume.voxels.size() != static_cast<std::size_t>(volume.grid.voxel_count()))
    throw InvalidInput("smooth_anisotropic: volume has " + std::to_string(volume.voxels.size()) +
                       " voxels, its grid needs " + std::to_string(volume.grid.voxel_count()));
  if (!(options.conductance > 0.0) || !(options.time_step_rel > 0.0))
    throw InvalidInput("smooth_anisotropic: conductance and time_step_rel must be > 0");
  if (options.method == SmoothMethod::PeronaMalik) return diffuse_perona_malik(volume, options, progress);
  using Curvature = itk::CurvatureAnisotropicDiffusionImageFilter<ItkImage, ItkImage>;
  using Gradient = itk::GradientAnisotropicDiffusionImageFilter<ItkImage, ItkImage>;
  if (options.method == SmoothMethod::CurvatureAnisotropic) return run<Curvature>(volume, options, progress);
  return run<Gradient>(volume, options, progress);
}

}  // namespace psm
