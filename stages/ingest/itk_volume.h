#pragma once
// psm::Volume -> ITK image conversion (for the writers and the optional ITK filters). ITK translation units only (psmesh_itk): never include system Eigen next to this.
#include <itkImage.h>
#include <itkImportImageFilter.h>

#include <algorithm>

#include "pipeline/volume.h"

namespace psm::itk_bridge {

template <class TImage>
void set_grid(TImage* image, const Grid& g) {
  typename TImage::RegionType region;
  typename TImage::PointType origin;
  typename TImage::SpacingType spacing;
  typename TImage::DirectionType direction;
  for (unsigned a = 0; a < 3; ++a) {
    region.SetIndex(a, 0);
    region.SetSize(a, static_cast<itk::SizeValueType>(g.size[a]));
    origin[a] = g.origin_mm[a];
    spacing[a] = g.spacing_mm[a];
    for (unsigned c = 0; c < 3; ++c) direction[a][c] = g.direction[a][c];
  }
  image->SetRegions(region);
  image->SetOrigin(origin);
  image->SetSpacing(spacing);
  image->SetDirection(direction);
}

//! Copies a psm::Image into a new ITK image of pixel type TOut (static_cast per voxel).
template <class TOut, class T>
typename itk::Image<TOut, 3>::Pointer to_itk(const Image<T>& in) {
  auto image = itk::Image<TOut, 3>::New();
  set_grid(image.GetPointer(), in.grid);
  image->Allocate();
  std::transform(in.voxels.begin(), in.voxels.end(), image->GetBufferPointer(),
                 [](T v) { return static_cast<TOut>(v); });
  return image;
}

}  // namespace psm::itk_bridge
