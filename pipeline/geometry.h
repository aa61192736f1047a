#pragma once
// Small fixed-size vector and matrix types for image geometry. Deliberately not Eigen: this header is included by the
// ITK translation units (stages/ingest, stages/preprocess), where system Eigen cannot be used (ITK bundles its own).
#include <array>
#include <cmath>
#include <cstdint>

namespace psm {

using Vec3 = std::array<double, 3>;
using Mat3 = std::array<std::array<double, 3>, 3>;  //!< row-major: M[row][col]
using Index3 = std::array<std::int64_t, 3>;

inline Vec3 operator+(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline Vec3 operator-(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline Vec3 operator*(double s, const Vec3& a) { return {s * a[0], s * a[1], s * a[2]}; }
inline double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }
inline bool all_finite(const Vec3& a) { return std::isfinite(a[0]) && std::isfinite(a[1]) && std::isfinite(a[2]); }

inline Vec3 mul(const Mat3& M, const Vec3& v) {
  return {M[0][0] * v[0] + M[0][1] * v[1] + M[0][2] * v[2], M[1][0] * v[0] + M[1][1] * v[1] + M[1][2] * v[2],
          M[2][0] * v[0] + M[2][1] * v[1] + M[2][2] * v[2]};
}
inline Mat3 transpose(const Mat3& M) {
  Mat3 T{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) T[r][c] = M[c][r];
  return T;
}
inline Mat3 identity3() { return {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}}; }

//! Sampling grid of a volume in the world frame (LPS, millimetres), ITK's convention:
//! lps = origin + direction * diag(spacing) * ijk, where ijk is the continuous voxel index (voxel centres at integers)
//! and direction's columns are the unit world directions of the i, j, k axes.
struct Grid {
  Index3 size{0, 0, 0};          //!< voxels along i, j, k
  Vec3 origin_mm{0, 0, 0};       //!< LPS position of voxel (0,0,0)'s centre
  Vec3 spacing_mm{1, 1, 1};      //!< voxel pitch along i, j, k
  Mat3 direction = identity3();  //!< direction cosines, columns = axes

  std::int64_t voxel_count() const { return size[0] * size[1] * size[2]; }
  Vec3 index_to_lps(const Vec3& ijk) const;
  Vec3 lps_to_index(const Vec3& lps) const;  //!< continuous index
  bool contains_index(const Vec3& ijk) const;  //!< inside the hull of voxel centres
  Vec3 extent_mm() const { return {size[0] * spacing_mm[0], size[1] * spacing_mm[1], size[2] * spacing_mm[2]}; }
  double min_spacing_mm() const;
};

//! Axis-aligned box of voxel indices: lo inclusive, hi exclusive.
struct IndexBox {
  Index3 lo{0, 0, 0};
  Index3 hi{0, 0, 0};
  std::int64_t size(int axis) const { return hi[axis] - lo[axis]; }
  bool empty() const { return size(0) <= 0 || size(1) <= 0 || size(2) <= 0; }
};

//! Throws psm::InvalidExam unless sizes are >= 1, spacings finite and > 0 and the direction is orthonormal.
void validate_grid(const Grid& grid, const char* what);

}  // namespace psm
