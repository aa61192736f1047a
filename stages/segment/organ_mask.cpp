// organ_mask: rasterise each mesh on the organ's bounding box of the grid, fill the seams between pairs of meshes
// with exact distance transforms, paste the box into the full grid.
#include "stages/segment/organ_mask.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "pipeline/errors.h"
#include "stages/evaluate/metrics.h"
#include "stages/preprocess/preprocess.h"
#include "stages/segment/rasterize.h"

namespace psm {

OrganMaskResult organ_mask(const std::vector<SurfaceMesh>& closed_meshes, const Grid& grid,
                           const OrganMaskOptions& options) {
  validate_grid(grid, "organ_mask");
  if (!(options.seam_gap_mm >= 0.0) || !std::isfinite(options.seam_gap_mm))
    throw InvalidInput("organ_mask: seam_gap_mm must be finite and >= 0, got " + std::to_string(options.seam_gap_mm));
  OrganMaskResult out;
  out.mask.grid = grid;
  out.mask.voxels.assign(static_cast<std::size_t>(grid.voxel_count()), 0);
  if (closed_meshes.empty()) return out;

  // Bounding box of all meshes in index space, grown by the gap and a voxel, clamped to the grid.
  IndexBox box;
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (const SurfaceMesh& m : closed_meshes)
    for (const Vec3& p : m.vertices_lps_mm) {
      const Vec3 ijk = grid.lps_to_index(p);
      for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], ijk[a]), hi[a] = std::max(hi[a], ijk[a]);
    }
  for (int a = 0; a < 3; ++a) {
    const double grow = options.seam_gap_mm / grid.spacing_mm[a] + 1.0;
    box.lo[a] = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(lo[a] - grow)), 0, grid.size[a]);
    box.hi[a] = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::ceil(hi[a] + grow)) + 1, 0, grid.size[a]);
    if (box.hi[a] <= box.lo[a]) return out;  // entirely outside the grid
  }
  const Grid sub = crop_grid(grid, box);
  const std::size_t n = static_cast<std::size_t>(sub.voxel_count());

  std::vector<std::uint8_t> inside(n, 0), seam(n, 0);
  // With seams: per voxel, how many meshes lie within seam_gap_mm (counted up to 2, all the seam test needs), from one
  // distance transform per mesh in one reused buffer (a transform kept per mesh cost 8 bytes per voxel and mesh).
  const bool seams = options.seam_gap_mm > 0.0 && closed_meshes.size() > 1;
  const double g2 = options.seam_gap_mm * options.seam_gap_mm;
  std::vector<std::uint8_t> near(seams ? n : 0, 0);
  Image<double> d2;
  for (const SurfaceMesh& m : closed_meshes) {
    const Mask one =
        rasterize_meshes({m}, sub, {.labels = {}, .fill_rule = FillRule::NonZero, .threads = options.threads});
    for (std::size_t i = 0; i < n; ++i) inside[i] |= one.voxels[i];
    if (!seams) continue;
    squared_distance_transform_mm2(one, d2, options.threads);
    for (std::size_t i = 0; i < n; ++i)
      if (d2.voxels[i] <= g2 && near[i] < 2) ++near[i];
  }
  d2 = Image<double>{};
  if (seams) {
    std::vector<std::uint8_t> other(n, 0);
    if (options.exclude != nullptr && !options.exclude->empty())
      other = rasterize_meshes(*options.exclude, sub,
                               {.labels = {}, .fill_rule = FillRule::NonZero, .threads = options.threads})
                  .voxels;
    // With anchors: per voxel, how many meshes have an anchor within seam_gap_mm + anchor_radius_mm.
    std::vector<std::uint8_t> anchored;
    if (!options.seam_anchors.empty()) {
      if (options.seam_anchors.size() != closed_meshes.size())
        throw InvalidInput("organ_mask: " + std::to_string(options.seam_anchors.size()) + " anchor lists for " +
                           std::to_string(closed_meshes.size()) + " meshes");
      if (!(options.anchor_radius_mm >= 0.0) || !std::isfinite(options.anchor_radius_mm))
        throw InvalidInput("organ_mask: anchor_radius_mm must be finite and >= 0, got " +
                           std::to_string(options.anchor_radius_mm));
      anchored.assign(n, 0);
      std::vector<std::uint8_t> mine(n, 0);
      const double r = options.seam_gap_mm + options.anchor_radius_mm, r2 = r * r;
      for (const std::vector<Vec3>& anchors : options.seam_anchors) {
        std::fill(mine.begin(), mine.end(), 0);
        for (const Vec3& a : anchors) {
          if (!all_finite(a)) throw InvalidInput("organ_mask: an anchor is not finite");
          const Vec3 c = sub.lps_to_index(a);
          Index3 lo{}, hi{};
          for (int ax = 0; ax < 3; ++ax) {
            const double reach = r / sub.spacing_mm[ax] + 1.0;  // index reach of the ball (any direction matrix)
            lo[ax] = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(c[ax] - reach)), 0, sub.size[ax]);
            hi[ax] = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::ceil(c[ax] + reach)) + 1, 0, sub.size[ax]);
          }
          // The direction matrix is orthonormal (validate_grid), so distances are those of the scaled index offsets.
          for (std::int64_t k = lo[2]; k < hi[2]; ++k) {
            const double dz = (static_cast<double>(k) - c[2]) * sub.spacing_mm[2];
            for (std::int64_t j = lo[1]; j < hi[1]; ++j) {
              const double dy = (static_cast<double>(j) - c[1]) * sub.spacing_mm[1], dyz = dy * dy + dz * dz;
              if (dyz > r2) continue;
              for (std::int64_t i = lo[0]; i < hi[0]; ++i) {
                const double dx = (static_cast<double>(i) - c[0]) * sub.spacing_mm[0];
                if (dx * dx + dyz <= r2) mine[static_cast<std::size_t>(i + sub.size[0] * (j + sub.size[1] * k))] = 1;
              }
            }
          }
        }
        for (std::size_t i = 0; i < n; ++i) anchored[i] = static_cast<std::uint8_t>(anchored[i] + mine[i]);
      }
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (inside[i] || other[i]) continue;
      if (near[i] < 2) continue;
      if (!anchored.empty() && anchored[i] < 2) {
        ++out.unanchored_voxels;
        continue;
      }
      seam[i] = 1;
    }
  }
  for (std::int64_t k = 0; k < sub.size[2]; ++k)
    for (std::int64_t j = 0; j < sub.size[1]; ++j)
      for (std::int64_t i = 0; i < sub.size[0]; ++i) {
        const std::size_t s = static_cast<std::size_t>(i + sub.size[0] * (j + sub.size[1] * k));
        if (!(inside[s] || seam[s])) continue;
        out.mask.at(box.lo[0] + i, box.lo[1] + j, box.lo[2] + k) = 1;
        (inside[s] ? out.union_voxels : out.seam_voxels)++;
      }
  return out;
}

}  // namespace psm
