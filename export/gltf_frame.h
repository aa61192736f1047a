#pragma once
// The one place where psmesh's scanner frame (DICOM patient LPS, millimetres) meets glTF 2.0's frame (metres,
// right-handed, +Y up, +Z front). For a patient lying in the scanner, glTF's axes are
//   X = L (patient left), Y = S (superior, "up" for a standing patient), Z = A = -P (anterior, the viewer's side),
// scaled by 0.001: gltf = 0.001 * (x_L, z_S, -y_P). The rotation part has determinant +1 (a proper rotation), so
// counter-clockwise-outward triangles stay counter-clockwise-outward and normals need no flip.
#include <array>

#include "pipeline/geometry.h"

namespace psm {

inline constexpr double kGltfMetresPerMm = 0.001;

//! A point in LPS millimetres -> glTF metres.
Vec3 lps_mm_to_gltf(const Vec3& p_lps_mm);
//! A point in glTF metres -> LPS millimetres (exact inverse of lps_mm_to_gltf up to rounding).
Vec3 gltf_to_lps_mm(const Vec3& p_gltf_m);
//! A direction or unit normal in LPS -> glTF (rotation only, no scale: unit vectors stay unit).
Vec3 lps_direction_to_gltf(const Vec3& d_lps);
//! A direction or unit normal in glTF -> LPS (rotation only).
Vec3 gltf_direction_to_lps(const Vec3& d_gltf);

//! 4x4 homogeneous matrix, column-major (glTF's and OpenGL's order: element (row r, col c) at [4 c + r]), mapping glTF
//! metres to LPS millimetres: lps = M * (gltf, 1). It is written into the .glb's extras as "gltf_to_lps_mm".
std::array<double, 16> gltf_to_lps_mm_matrix();
//! The inverse of gltf_to_lps_mm_matrix(): LPS millimetres -> glTF metres, column-major.
std::array<double, 16> lps_mm_to_gltf_matrix();

}  // namespace psm
