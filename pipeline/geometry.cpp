#include "pipeline/geometry.h"

#include <algorithm>
#include <sstream>

#include "pipeline/errors.h"

namespace psm {

Vec3 Grid::index_to_lps(const Vec3& ijk) const {
  const Vec3 scaled{ijk[0] * spacing_mm[0], ijk[1] * spacing_mm[1], ijk[2] * spacing_mm[2]};
  return origin_mm + mul(direction, scaled);
}

Vec3 Grid::lps_to_index(const Vec3& lps) const {
  // direction is orthonormal (validate_grid), so its inverse is its transpose.
  const Vec3 local = mul(transpose(direction), lps - origin_mm);
  return {local[0] / spacing_mm[0], local[1] / spacing_mm[1], local[2] / spacing_mm[2]};
}

bool Grid::contains_index(const Vec3& ijk) const {
  for (int a = 0; a < 3; ++a)
    if (!(ijk[a] >= 0.0 && ijk[a] <= static_cast<double>(size[a] - 1))) return false;
  return true;
}

double Grid::min_spacing_mm() const { return std::min({spacing_mm[0], spacing_mm[1], spacing_mm[2]}); }

void validate_grid(const Grid& grid, const char* what) {
  for (int a = 0; a < 3; ++a) {
    if (grid.size[a] < 1) {
      std::ostringstream s;
      s << what << ": size along axis " << a << " is " << grid.size[a] << " (must be >= 1)";
      throw InvalidExam(s.str());
    }
    if (!std::isfinite(grid.spacing_mm[a]) || !(grid.spacing_mm[a] > 0.0)) {
      std::ostringstream s;
      s << what << ": spacing along axis " << a << " is " << grid.spacing_mm[a] << " mm (must be finite and > 0)";
      throw InvalidExam(s.str());
    }
  }
  if (!all_finite(grid.origin_mm)) throw InvalidExam(std::string(what) + ": origin is not finite");
  for (int c = 0; c < 3; ++c) {
    const Vec3 col{grid.direction[0][c], grid.direction[1][c], grid.direction[2][c]};
    if (!all_finite(col) || std::abs(norm(col) - 1.0) > 1e-4)
      throw InvalidExam(std::string(what) + ": direction column " + std::to_string(c) + " is not a unit vector");
    for (int d = c + 1; d < 3; ++d) {
      const Vec3 other{grid.direction[0][d], grid.direction[1][d], grid.direction[2][d]};
      if (std::abs(dot(col, other)) > 1e-4)
        throw InvalidExam(std::string(what) + ": direction columns " + std::to_string(c) + " and " +
                          std::to_string(d) + " are not orthogonal");
    }
  }
}

}  // namespace psm
