#pragma once
// Voxel data on a Grid (LPS, mm). Plain data: a Grid and a flat vector, i fastest (ITK/NIfTI order).
// No ITK and no Eigen here, so both worlds can include it.
#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/geometry.h"

namespace psm {

template <class T>
struct Image {
  Grid grid;
  std::vector<T> voxels;  //!< size == grid.voxel_count(), index = i + size_i * (j + size_j * k)

  Image() = default;
  explicit Image(const Grid& g, T fill = T{}) : grid(g), voxels(static_cast<std::size_t>(g.voxel_count()), fill) {}

  std::size_t linear(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return static_cast<std::size_t>(i + grid.size[0] * (j + grid.size[1] * k));
  }
  T& at(std::int64_t i, std::int64_t j, std::int64_t k) { return voxels[linear(i, j, k)]; }
  const T& at(std::int64_t i, std::int64_t j, std::int64_t k) const { return voxels[linear(i, j, k)]; }
  bool empty() const { return voxels.empty(); }
};

using Volume = Image<float>;        //!< intensities: HU for CT (rescale applied), arbitrary units for MR
using Mask = Image<std::uint8_t>;   //!< 0 outside, non-zero inside

enum class Modality { Unknown, CT, MR };
const char* modality_name(Modality m);

//! Where an exam came from, kept so every output can be traced back to the scanner.
struct ExamInfo {
  std::string source_path;      //!< file or DICOM folder as given
  std::string format;           //!< "nifti", "nrrd", "metaimage", "dicom", ...
  Modality modality = Modality::Unknown;
  std::string modality_source;  //!< "dicom-tag", "option" or "intensity-heuristic"
  std::string stored_pixel_type;  //!< e.g. "int16", "float32" (before conversion to float)
  double rescale_slope = 1.0;   //!< applied: value = stored * slope + intercept
  double rescale_intercept = 0.0;
  // DICOM identifiers (empty for other formats)
  std::string series_instance_uid, study_instance_uid, patient_id, manufacturer, series_description;
  std::int64_t file_count = 1;
};

struct Exam {
  Volume image;
  ExamInfo info;
};

//! Trilinear sample at a continuous index; indices are clamped to the voxel-centre hull (edge voxels extend outward).
//! Inline: the correspondence search calls it tens of millions of times per segmentation.
inline float sample_trilinear(const Volume& v, const Vec3& ijk) {
  std::int64_t i0[3], step[3];
  double t[3];
  for (int a = 0; a < 3; ++a) {
    const std::int64_t n = v.grid.size[a];
    const double x = std::clamp(ijk[a], 0.0, static_cast<double>(n - 1));
    i0[a] = std::min(static_cast<std::int64_t>(x), std::max<std::int64_t>(n - 2, 0));  // x >= 0: floor
    t[a] = x - static_cast<double>(i0[a]);
    step[a] = i0[a] + 1 < n ? 1 : 0;  // a one-voxel axis samples its only voxel
  }
  const std::int64_t sx = step[0], sy = step[1] * v.grid.size[0], sz = step[2] * v.grid.size[0] * v.grid.size[1];
  const float* p = v.voxels.data() + v.linear(i0[0], i0[1], i0[2]);
  auto lerp = [](double a, double b, double s) { return a + (b - a) * s; };
  const double c00 = lerp(p[0], p[sx], t[0]);
  const double c10 = lerp(p[sy], p[sy + sx], t[0]);
  const double c01 = lerp(p[sz], p[sz + sx], t[0]);
  const double c11 = lerp(p[sz + sy], p[sz + sy + sx], t[0]);
  return static_cast<float>(lerp(lerp(c00, c10, t[1]), lerp(c01, c11, t[1]), t[2]));
}

}  // namespace psm
