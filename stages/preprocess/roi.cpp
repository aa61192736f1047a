// Region of interest: the seeds' bounding box plus a margin, grown where a cheap organ estimate reaches its border.
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

#include "pipeline/errors.h"
#include "stages/preprocess/preprocess.h"

namespace psm {

namespace {

// Index rounding tolerance, in voxels. NIfTI headers hold the origin and spacing in float32, so an exam read back
// places its voxel centres (and seeds clicked on them) off the integers by half a float32 step of the coordinates:
// 1e-5 voxel on the phantom, 6e-5 voxel on a 0.5 mm grid 1 m from the scanner's origin (CT table positions), and
// differently for each storage order. With a hair of 1e-6 a seed on a voxel centre gained a voxel of ROI on one side
// only, and the phantom stored as RAS instead of LPS segmented differently (meshes up to 5 mm apart). (Hairs of
// 1e-3 voxel here and in the seed balls of features.cpp changed three of the five real livers, Dice by up to 0.003:
// voxels on the verge are taken or not, and the segmentation follows them. Keep it small.)
constexpr double kIndexHair = 1e-4;

std::int64_t margin_voxels(double margin_mm, double spacing_mm) {
  return static_cast<std::int64_t>(std::ceil(std::max(0.0, margin_mm) / spacing_mm - kIndexHair));
}

std::string box_text(const IndexBox& b) {
  std::ostringstream s;
  s << "[" << b.lo[0] << "," << b.lo[1] << "," << b.lo[2] << ")-[" << b.hi[0] << "," << b.hi[1] << "," << b.hi[2]
    << ")";
  return s.str();
}

//! Which faces of `roi` (lo/hi per axis) the organ estimate touches.
struct Touch {
  bool lo[3] = {false, false, false};
  bool hi[3] = {false, false, false};
};

//! The ROI on a coarse grid: block means of about kBlockMm (at least 2 voxels) per axis. Averaging brings the noise
//! down so that an intensity window can separate an organ from neighbours only a few noise sigmas brighter or darker.
//! The tiling does not depend on the storage order: along each axis the blocks start at the ROI face with the lowest
//! coordinate on the LPS axis the exam's axis mostly follows (the R, A or I side), so an exam stored as RAS is cut
//! into the same blocks as the same exam stored as LPS (the partial block lies at the same end), and each block's sum
//! is taken in double (exact for integer-valued exams, whatever the order of the terms).
struct Blocks {
  std::int64_t st[3], nb[3];
  bool reversed[3];  //!< blocks counted from the ROI's hi face along this axis
  IndexBox roi;
  std::vector<float> mean;
  std::size_t id(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return static_cast<std::size_t>(i + nb[0] * (j + nb[1] * k));
  }
  //! Block index along `axis` of the exam voxel index `i` (inside the ROI).
  std::int64_t of(int axis, std::int64_t i) const {
    return (reversed[axis] ? roi.hi[axis] - 1 - i : i - roi.lo[axis]) / st[axis];
  }
};

constexpr double kBlockMm = 3.0;
constexpr double kWindowBallMm = 5.0;

//! Whether the exam's axis `a` runs against the LPS axis it mostly follows.
bool runs_against_lps(const Grid& g, int a) {
  int dominant = 0;
  for (int r = 1; r < 3; ++r)
    if (std::abs(g.direction[r][a]) > std::abs(g.direction[dominant][a])) dominant = r;
  return g.direction[dominant][a] < 0.0;
}

Blocks block_means(const Volume& exam, const IndexBox& roi) {
  const Grid& g = exam.grid;
  Blocks b;
  b.roi = roi;
  const double block_mm = std::max(kBlockMm, 2.0 * g.min_spacing_mm());
  std::vector<std::int64_t> block_of[3];  // block index per ROI offset, per axis
  for (int a = 0; a < 3; ++a) {
    b.st[a] = std::max<std::int64_t>(1, std::llround(block_mm / g.spacing_mm[a]));
    b.nb[a] = (roi.size(a) + b.st[a] - 1) / b.st[a];
    b.reversed[a] = runs_against_lps(g, a);
    for (std::int64_t i = roi.lo[a]; i < roi.hi[a]; ++i) block_of[a].push_back(b.of(a, i));
  }
  std::vector<double> sum(static_cast<std::size_t>(b.nb[0] * b.nb[1] * b.nb[2]), 0.0);
  const std::int64_t n = roi.size(0);
  for (std::int64_t k = roi.lo[2]; k < roi.hi[2]; ++k) {  // row by row, in memory order
    const std::int64_t bk = block_of[2][static_cast<std::size_t>(k - roi.lo[2])];
    for (std::int64_t j = roi.lo[1]; j < roi.hi[1]; ++j) {
      const float* row = &exam.at(roi.lo[0], j, k);
      double* dst = sum.data() + b.id(0, block_of[1][static_cast<std::size_t>(j - roi.lo[1])], bk);
      for (std::int64_t e = 0; e < n; ++e) dst[block_of[0][static_cast<std::size_t>(e)]] += row[e];
    }
  }
  b.mean.resize(sum.size());
  for (std::int64_t bk = 0; bk < b.nb[2]; ++bk)
    for (std::int64_t bj = 0; bj < b.nb[1]; ++bj)
      for (std::int64_t bi = 0; bi < b.nb[0]; ++bi) {
        const std::int64_t c[3] = {bi, bj, bk};
        double count = 1.0;
        for (int a = 0; a < 3; ++a) count *= static_cast<double>(std::min(b.st[a], roi.size(a) - c[a] * b.st[a]));
        b.mean[b.id(bi, bj, bk)] = static_cast<float>(sum[b.id(bi, bj, bk)] / count);
      }
  return b;
}

//! Seeded 6-connected flood fill of one organ on the blocks, within the window [p5, p95] (widened by 10 %) of the
//! block means within kWindowBallMm of its seeds (at least the seeds' own blocks). Returns the faces it touches.
Touch flood_organ(const Volume& exam, const OrganSeeds& organ, const Blocks& b) {
  const IndexBox& roi = b.roi;
  const Grid& g = exam.grid;
  Touch touch;
  std::vector<float> samples;
  std::vector<std::size_t> queue;
  std::vector<std::uint8_t> visited(b.mean.size(), 0);
  for (const Seed& seed : organ.points) {
    const Vec3 c = g.lps_to_index(seed.lps_mm);
    std::int64_t sb[3], lo[3], hi[3];
    bool inside = true;
    for (int a = 0; a < 3; ++a) {
      // The seed's voxel, rounded in the blocks' direction (a seed half-way between two voxels takes the same one in
      // every storage order).
      const double n1 = static_cast<double>(g.size[a] - 1);
      const std::int64_t v = b.reversed[a] ? g.size[a] - 1 - std::llround(n1 - c[a]) : std::llround(c[a]);
      if (v < roi.lo[a] || v >= roi.hi[a]) {
        inside = false;
        break;
      }
      sb[a] = b.of(a, v);
      const double r = kWindowBallMm / (g.spacing_mm[a] * static_cast<double>(b.st[a]));  // in blocks
      lo[a] = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::floor(sb[a] - r)));
      hi[a] = std::min<std::int64_t>(b.nb[a] - 1, static_cast<std::int64_t>(std::ceil(sb[a] + r)));
    }
    if (!inside) continue;
    const std::size_t id = b.id(sb[0], sb[1], sb[2]);
    if (!visited[id]) {
      visited[id] = 1;
      queue.push_back(id);
    }
    samples.push_back(b.mean[id]);
    for (std::int64_t k = lo[2]; k <= hi[2]; ++k)
      for (std::int64_t j = lo[1]; j <= hi[1]; ++j)
        for (std::int64_t i = lo[0]; i <= hi[0]; ++i) {
          // distance between block centres in mm
          const std::int64_t d[3] = {i - sb[0], j - sb[1], k - sb[2]};
          double d2 = 0.0;
          for (int a = 0; a < 3; ++a) {
            const double mm = static_cast<double>(d[a] * b.st[a]) * g.spacing_mm[a];
            d2 += mm * mm;
          }
          if (d2 > 0.0 && d2 <= kWindowBallMm * kWindowBallMm) samples.push_back(b.mean[b.id(i, j, k)]);
        }
  }
  if (queue.empty()) return touch;
  auto percentile = [&](double q) {
    const auto at = static_cast<std::ptrdiff_t>(std::llround(q * static_cast<double>(samples.size() - 1)));
    std::nth_element(samples.begin(), samples.begin() + at, samples.end());
    return samples[static_cast<std::size_t>(at)];
  };
  const float p5 = percentile(0.05), p95 = percentile(0.95);
  // 10 % of the spread, plus a hair of float rounding (about 16 ulps of the values) so that the block means of a
  // perfectly flat organ stay inside. (A hair of 1e-4 of the values, as before, outweighed the spread of an exam stored
  // as 1000 + 0.001 x I, and the estimate flooded the whole exam.)
  const float widen = 0.1f * (p95 - p5) + 1e-6f * (std::abs(p5) + std::abs(p95)) + 1e-30f;
  const float wlo = p5 - widen, whi = p95 + widen;

  const std::int64_t stride[3] = {1, b.nb[0], b.nb[0] * b.nb[1]};
  for (std::size_t q = 0; q < queue.size(); ++q) {
    const std::int64_t s = static_cast<std::int64_t>(queue[q]);
    const std::int64_t c[3] = {s % b.nb[0], (s / b.nb[0]) % b.nb[1], s / (b.nb[0] * b.nb[1])};
    for (int a = 0; a < 3; ++a) {
      // Block 0 lies at the ROI's lo face, or at its hi face when the blocks run reversed.
      if (c[a] == 0) (b.reversed[a] ? touch.hi : touch.lo)[a] = true;
      if (c[a] == b.nb[a] - 1) (b.reversed[a] ? touch.lo : touch.hi)[a] = true;
      for (int dir = -1; dir <= 1; dir += 2) {
        if (c[a] + dir < 0 || c[a] + dir >= b.nb[a]) continue;
        const std::size_t nid = static_cast<std::size_t>(s + dir * stride[a]);
        if (visited[nid]) continue;
        const float v = b.mean[nid];
        if (v < wlo || v > whi) continue;
        visited[nid] = 1;
        queue.push_back(nid);
      }
    }
  }
  return touch;
}

}  // namespace

IndexBox seed_roi(const Grid& grid, const SeedSet& seeds, double margin_mm) {
  if (total_seed_count(seeds) == 0) throw InvalidInput("seed_roi: no seeds");
  Vec3 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
          std::numeric_limits<double>::infinity()};
  Vec3 hi = -1.0 * lo;
  for (const OrganSeeds& organ : seeds)
    for (const Seed& seed : organ.points) {
      const Vec3 c = grid.lps_to_index(seed.lps_mm);
      if (!all_finite(c))
        throw InvalidInput("seed_roi: seed '" + seed.label + "' of " + organ.organ + " is not finite");
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], c[a]);
        hi[a] = std::max(hi[a], c[a]);
      }
    }
  IndexBox box;
  for (int a = 0; a < 3; ++a) {
    const double m = static_cast<double>(margin_voxels(margin_mm, grid.spacing_mm[a]));
    // Every voxel centre within the margin of the seeds' box, per axis; hi exclusive.
    // (A hair of tolerance so that seeds placed on voxel centres do not gain a voxel from rounding in lps_to_index or
    // in the header.)
    const double l = std::floor(lo[a] - m + kIndexHair), h = std::ceil(hi[a] + m - kIndexHair) + 1.0;
    box.lo[a] = static_cast<std::int64_t>(std::clamp(l, 0.0, static_cast<double>(grid.size[a])));
    box.hi[a] = static_cast<std::int64_t>(std::clamp(h, 0.0, static_cast<double>(grid.size[a])));
  }
  if (box.empty()) throw InvalidInput("seed_roi: the seeds' box " + box_text(box) + " lies outside the grid");
  return box;
}

IndexBox grow_roi_to_organ(const Volume& exam, const SeedSet& seeds, IndexBox roi, const CropOptions& options,
                           int* growth_steps) {
  if (growth_steps) *growth_steps = 0;
  const Grid& g = exam.grid;
  for (int a = 0; a < 3; ++a) {
    roi.lo[a] = std::clamp<std::int64_t>(roi.lo[a], 0, g.size[a]);
    roi.hi[a] = std::clamp<std::int64_t>(roi.hi[a], 0, g.size[a]);
  }
  if (roi.empty() || options.max_growth_steps <= 0 || total_seed_count(seeds) == 0) return roi;
  int steps = 0;
  while (steps < options.max_growth_steps) {
    const Blocks blocks = block_means(exam, roi);
    Touch t;
    for (const OrganSeeds& organ : seeds) {
      const Touch o = flood_organ(exam, organ, blocks);
      for (int a = 0; a < 3; ++a) {
        t.lo[a] = t.lo[a] || o.lo[a];
        t.hi[a] = t.hi[a] || o.hi[a];
      }
    }
    bool grown = false;
    for (int a = 0; a < 3; ++a) {
      const std::int64_t m = std::max<std::int64_t>(1, margin_voxels(options.margin_mm, g.spacing_mm[a]));
      if (t.lo[a] && roi.lo[a] > 0) {
        roi.lo[a] = std::max<std::int64_t>(0, roi.lo[a] - m);
        grown = true;
      }
      if (t.hi[a] && roi.hi[a] < g.size[a]) {
        roi.hi[a] = std::min(g.size[a], roi.hi[a] + m);
        grown = true;
      }
    }
    if (!grown) break;
    ++steps;
  }
  if (growth_steps) *growth_steps = steps;
  return roi;
}

Grid crop_grid(const Grid& grid, const IndexBox& box) {
  Grid g = grid;
  g.size = {box.size(0), box.size(1), box.size(2)};
  g.origin_mm = grid.index_to_lps(
      {static_cast<double>(box.lo[0]), static_cast<double>(box.lo[1]), static_cast<double>(box.lo[2])});
  return g;
}

Volume crop(const Volume& in, const IndexBox& box) {
  for (int a = 0; a < 3; ++a)
    if (box.lo[a] < 0 || box.hi[a] > in.grid.size[a] || box.size(a) <= 0)
      throw InvalidInput("crop: box " + box_text(box) + " is empty or not inside the grid of size " +
                         std::to_string(in.grid.size[0]) + "x" + std::to_string(in.grid.size[1]) + "x" +
                         std::to_string(in.grid.size[2]));
  Volume out(crop_grid(in.grid, box));
  float* dst = out.voxels.data();
  for (std::int64_t k = box.lo[2]; k < box.hi[2]; ++k)
    for (std::int64_t j = box.lo[1]; j < box.hi[1]; ++j) {
      const float* src = &in.at(box.lo[0], j, k);
      dst = std::copy(src, src + box.size(0), dst);
    }
  return out;
}

}  // namespace psm
