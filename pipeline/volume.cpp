#include "pipeline/volume.h"

#include <algorithm>
#include <cmath>

namespace psm {

const char* modality_name(Modality m) {
  switch (m) {
    case Modality::CT: return "CT";
    case Modality::MR: return "MR";
    case Modality::Unknown: break;
  }
  return "unknown";
}

float sample_trilinear(const Volume& v, const Vec3& ijk) {
  std::int64_t i0[3];
  double t[3];
  for (int a = 0; a < 3; ++a) {
    const double hi = static_cast<double>(v.grid.size[a] - 1);
    const double x = std::clamp(ijk[a], 0.0, hi);
    const double f = std::floor(x);
    i0[a] = std::min(static_cast<std::int64_t>(f), std::max<std::int64_t>(v.grid.size[a] - 2, 0));
    t[a] = x - static_cast<double>(i0[a]);
  }
  const std::int64_t i1 = std::min(i0[0] + 1, v.grid.size[0] - 1);
  const std::int64_t j1 = std::min(i0[1] + 1, v.grid.size[1] - 1);
  const std::int64_t k1 = std::min(i0[2] + 1, v.grid.size[2] - 1);
  auto lerp = [](double a, double b, double s) { return a + (b - a) * s; };
  const double c00 = lerp(v.at(i0[0], i0[1], i0[2]), v.at(i1, i0[1], i0[2]), t[0]);
  const double c10 = lerp(v.at(i0[0], j1, i0[2]), v.at(i1, j1, i0[2]), t[0]);
  const double c01 = lerp(v.at(i0[0], i0[1], k1), v.at(i1, i0[1], k1), t[0]);
  const double c11 = lerp(v.at(i0[0], j1, k1), v.at(i1, j1, k1), t[0]);
  return static_cast<float>(lerp(lerp(c00, c10, t[1]), lerp(c01, c11, t[1]), t[2]));
}

}  // namespace psm
