// LPS millimetres <-> glTF metres (see gltf_frame.h).
#include "export/gltf_frame.h"

namespace psm {

Vec3 lps_mm_to_gltf(const Vec3& p) { return kGltfMetresPerMm * lps_direction_to_gltf(p); }

Vec3 gltf_to_lps_mm(const Vec3& g) { return (1.0 / kGltfMetresPerMm) * gltf_direction_to_lps(g); }

Vec3 lps_direction_to_gltf(const Vec3& d) { return {d[0], d[2], -d[1]}; }

Vec3 gltf_direction_to_lps(const Vec3& g) { return {g[0], -g[2], g[1]}; }

std::array<double, 16> gltf_to_lps_mm_matrix() {
  const double s = 1.0 / kGltfMetresPerMm;
  // Columns are the images of glTF's unit axes: X -> +L, Y -> +S (LPS z), Z -> +A = -P (LPS -y).
  return {s, 0,  0, 0,  //
          0, 0,  s, 0,  //
          0, -s, 0, 0,  //
          0, 0,  0, 1};
}

std::array<double, 16> lps_mm_to_gltf_matrix() {
  const double s = kGltfMetresPerMm;
  // Columns are the images of LPS's unit axes: L -> +X, P -> -Z, S -> +Y.
  return {s, 0, 0,  0,  //
          0, 0, -s, 0,  //
          0, s, 0,  0,  //
          0, 0, 0,  1};
}

}  // namespace psm
