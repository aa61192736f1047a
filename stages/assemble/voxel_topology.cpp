// Voxel topology of the mask fallback; see voxel_topology.h. Flood fills go by runs along i (the background of a closed
// organ mask is most of its grid), the Euler count by padded rows in slabs of k on the workers.
#include "stages/assemble/voxel_topology.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"
#include "stages/evaluate/metrics.h"

namespace psm {
namespace {

//! Flood fill by runs along i: marks in `seen` every voxel (i, j, k) with `member` true that is connected to a seed
//! through member voxels, 6- or 26-connected. Each run is marked whole when found, and the stack holds runs, not
//! voxels (the background of a closed organ mask is most of its grid).
class RunFill {
 public:
  RunFill(const Index3& n, int connectivity, std::vector<std::uint8_t>& seen) : n_(n), seen_(seen) {
    reach_ = connectivity == 26 ? 1 : 0;
    for (std::int32_t dk = -1; dk <= 1; ++dk)
      for (std::int32_t dj = -1; dj <= 1; ++dj)
        if ((dj != 0 || dk != 0) && (connectivity == 26 || dj == 0 || dk == 0)) rows_.push_back({dj, dk});
  }

  //! Fills from voxel (i, j, k), if it is a member not yet seen; returns whether it was.
  template <class Member>
  bool fill(std::int64_t i, std::int64_t j, std::int64_t k, const Member& member) {
    if (!push_run(i, j, k, member)) return false;
    while (!stack_.empty()) {
      const Run r = stack_.back();
      stack_.pop_back();
      for (const auto& [dj, dk] : rows_) {
        const std::int64_t j2 = r.j + dj, k2 = r.k + dk;
        if (j2 < 0 || k2 < 0 || j2 >= n_[1] || k2 >= n_[2]) continue;
        const std::int64_t a = std::max<std::int64_t>(0, r.i0 - reach_),
                           b = std::min<std::int64_t>(n_[0], r.i1 + reach_);
        for (std::int64_t i2 = a; i2 < b; ++i2)
          if (push_run(i2, j2, k2, member)) i2 = stack_.back().i1;  // the run just marked ends before i1
      }
    }
    return true;
  }

 private:
  struct Run {
    std::int32_t j, k, i0, i1;  // voxels i0 .. i1 - 1 of row (j, k)
  };

  template <class Member>
  bool push_run(std::int64_t i, std::int64_t j, std::int64_t k, const Member& member) {
    const std::size_t row = static_cast<std::size_t>((k * n_[1] + j) * n_[0]);
    if (seen_[row + i] || !member(row + i)) return false;
    std::int64_t a = i, b = i + 1;
    while (a > 0 && !seen_[row + a - 1] && member(row + a - 1)) --a;
    while (b < n_[0] && !seen_[row + b] && member(row + b)) ++b;
    std::fill(seen_.begin() + static_cast<std::ptrdiff_t>(row + a),
              seen_.begin() + static_cast<std::ptrdiff_t>(row + b), std::uint8_t{1});
    stack_.push_back({static_cast<std::int32_t>(j), static_cast<std::int32_t>(k), static_cast<std::int32_t>(a),
                      static_cast<std::int32_t>(b)});
    return true;
  }

  Index3 n_;
  std::vector<std::uint8_t>& seen_;
  std::int64_t reach_ = 0;
  std::vector<std::pair<std::int32_t, std::int32_t>> rows_;
  std::vector<Run> stack_;
};

//! Number of 6- or 26-connected components of the foreground of `m` (`seen`: working memory).
std::int64_t components(const Mask& m, int connectivity, std::vector<std::uint8_t>& seen) {
  const Index3 n = m.grid.size;
  seen.assign(m.voxels.size(), 0);
  RunFill fill(n, connectivity, seen);
  const auto foreground = [&](std::size_t l) { return m.voxels[l] != 0; };
  std::int64_t count = 0;
  for (std::int64_t k = 0; k < n[2]; ++k)
    for (std::int64_t j = 0; j < n[1]; ++j)
      for (std::int64_t i = 0; i < n[0]; ++i) count += fill.fill(i, j, k, foreground);
  return count;
}

//! voxel_genus with 26-connectivity (`seen`: working memory of the component count).
std::int64_t genus_26(const Mask& m, std::vector<std::uint8_t>& seen) {
  const Index3 n = m.grid.size;
  // Lattice point (i, j, k) is the corner shared by voxels i-1..i, j-1..j, k-1..k; an edge along axis a starting at
  // a lattice point is shared by the 4 voxels around it; a face normal to axis a by the 2 voxels on either side.
  // Each lattice row (j, k) reads the four voxel rows around it, copied with a zero voxel at either end; the workers
  // take slabs of k and their integer counts are summed.
  const std::int64_t nx = n[0];
  const int threads = resolve_threads(0, n[2] + 1);
  std::vector<std::array<std::int64_t, 4>> counts(static_cast<std::size_t>(threads), {0, 0, 0, 0});
  std::atomic<bool> stop{false};
  run_workers(threads, stop, [&](int t) {
    std::int64_t v = 0, e = 0, f = 0, c = 0;
    std::vector<std::uint8_t> rows(static_cast<std::size_t>(4 * (nx + 2)), 0);
    std::uint8_t* r00 = rows.data() + 1;  // voxel row (j, k), then (j - 1, k), (j, k - 1), (j - 1, k - 1)
    std::uint8_t* r10 = r00 + (nx + 2);
    std::uint8_t* r01 = r10 + (nx + 2);
    std::uint8_t* r11 = r01 + (nx + 2);
    auto load = [&](std::uint8_t* row, std::int64_t j, std::int64_t k) {
      if (j < 0 || k < 0 || j >= n[1] || k >= n[2])
        std::fill(row, row + nx, std::uint8_t{0});
      else
        for (std::int64_t i = 0; i < nx; ++i) row[i] = m.voxels[m.linear(i, j, k)] != 0;
    };
    for (std::int64_t k = (n[2] + 1) * t / threads; k < (n[2] + 1) * (t + 1) / threads; ++k)
      for (std::int64_t j = 0; j <= n[1]; ++j) {
        load(r00, j, k), load(r10, j - 1, k), load(r01, j, k - 1), load(r11, j - 1, k - 1);
        for (std::int64_t i = 0; i <= nx; ++i) {
          const bool s000 = r00[i], s100 = r00[i - 1], s010 = r10[i], s110 = r10[i - 1];
          const bool s001 = r01[i], s101 = r01[i - 1], s011 = r11[i], s111 = r11[i - 1];
          c += s000;
          v += s000 || s100 || s010 || s110 || s001 || s101 || s011 || s111;
          e += s000 || s010 || s001 || s011;  // edge along i from (i, j, k): voxels (i, j-1..j, k-1..k)
          e += s000 || s100 || s001 || s101;  // along j: voxels (i-1..i, j, k-1..k)
          e += s000 || s100 || s010 || s110;  // along k: voxels (i-1..i, j-1..j, k)
          f += s000 || s100;                  // normal i at (i, j+1/2, k+1/2)
          f += s000 || s010;                  // normal j
          f += s000 || s001;                  // normal k
        }
      }
    counts[static_cast<std::size_t>(t)] = {v, e, f, c};
  });
  std::int64_t v = 0, e = 0, f = 0, c = 0;
  for (const auto& q : counts) v += q[0], e += q[1], f += q[2], c += q[3];
  return components(m, 26, seen) - (v - e + f - c);
}

}  // namespace

int DilationLevels::index_of(double r_mm) const {
  const auto it = std::lower_bound(radii_mm.begin(), radii_mm.end(), r_mm);
  return it != radii_mm.end() && *it == r_mm ? static_cast<int>(it - radii_mm.begin()) : -1;
}

DilationLevels dilation_levels(const Mask& m, std::vector<double> radii_mm, Image<double>& work) {
  DilationLevels out;
  std::erase_if(radii_mm, [](double r) { return !(r > 0.0); });
  std::sort(radii_mm.begin(), radii_mm.end());
  radii_mm.erase(std::unique(radii_mm.begin(), radii_mm.end()), radii_mm.end());
  if (radii_mm.empty() || radii_mm.size() > 254) return out;
  squared_distance_transform_mm2(m, work);
  std::vector<double> r2(radii_mm.size());
  for (std::size_t c = 0; c < r2.size(); ++c) r2[c] = radii_mm[c] * radii_mm[c];  // as close_and_fill squares them
  out.level.resize(m.voxels.size());
  const auto none = static_cast<std::uint8_t>(r2.size());
  for (std::size_t i = 0; i < out.level.size(); ++i) {
    const double d = work.voxels[i];
    // Squares of ascending radii ascend, so the first radius that reaches the voxel is found by a binary search.
    out.level[i] =
        !(d <= r2.back()) ? none : static_cast<std::uint8_t>(std::lower_bound(r2.begin(), r2.end(), d) - r2.begin());
  }
  out.radii_mm = std::move(radii_mm);
  return out;
}

void close_and_fill(Mask& m, double r_mm, const DilationLevels* levels, VoxelScratch& scratch) {
  const double r2 = r_mm * r_mm;
  if (r_mm > 0.0) {
    Mask& outside = scratch.outside;  // the complement of the dilation
    outside.grid = m.grid;
    outside.voxels.resize(m.voxels.size());
    if (const int c = levels ? levels->index_of(r_mm) : -1; c >= 0) {
      if (levels->level.size() != m.voxels.size())
        throw InvalidInput("close_and_fill: " + std::to_string(levels->level.size()) + " dilation levels for " +
                           std::to_string(m.voxels.size()) + " voxels");
      for (std::size_t i = 0; i < m.voxels.size(); ++i) outside.voxels[i] = levels->level[i] <= c ? 0 : 1;
    } else {
      squared_distance_transform_mm2(m, scratch.d_out);
      for (std::size_t i = 0; i < m.voxels.size(); ++i) outside.voxels[i] = scratch.d_out.voxels[i] <= r2 ? 0 : 1;
    }
    squared_distance_transform_mm2(outside, scratch.d_out);
    for (std::size_t i = 0; i < m.voxels.size(); ++i) m.voxels[i] = scratch.d_out.voxels[i] > r2 ? 1 : 0;
  }
  // Background reached from the grid border through 6-connected background.
  const Index3 n = m.grid.size;
  std::vector<std::uint8_t>& reached = scratch.reached;
  reached.assign(m.voxels.size(), 0);
  RunFill fill(n, 6, reached);
  const auto background = [&](std::size_t l) { return m.voxels[l] == 0; };
  for (std::int64_t k = 0; k < n[2]; ++k)
    for (std::int64_t j = 0; j < n[1]; ++j) {
      const bool border_row = j == 0 || k == 0 || j == n[1] - 1 || k == n[2] - 1;
      for (std::int64_t i = 0; i < n[0]; i = (border_row || i == n[0] - 1) ? i + 1 : n[0] - 1)
        fill.fill(i, j, k, background);
    }
  for (std::size_t l = 0; l < m.voxels.size(); ++l)
    if (!reached[l]) m.voxels[l] = 1;
}

std::int64_t voxel_genus(const Mask& m, int connectivity) {
  std::vector<std::uint8_t> seen;
  return voxel_genus(m, connectivity, seen);
}

std::int64_t voxel_genus(const Mask& m, int connectivity, std::vector<std::uint8_t>& seen) {
  if (connectivity != 6 && connectivity != 26)
    throw InvalidInput("voxel_genus: connectivity must be 6 or 26, got " + std::to_string(connectivity));
  if (connectivity == 26) return genus_26(m, seen);
  const Index3 n = m.grid.size;
  auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) -> bool {
    if (i < 0 || j < 0 || k < 0 || i >= n[0] || j >= n[1] || k >= n[2]) return false;
    return m.voxels[m.linear(i, j, k)] != 0;
  };
  // The complex with a vertex per voxel, an edge per face-adjacent pair, a square per 2x2 block in one plane and
  // a cube per 2x2x2 block, all of whose voxels are set.
  std::int64_t v = 0, e = 0, f = 0, c = 0;
  for (std::int64_t k = 0; k < n[2]; ++k)
    for (std::int64_t j = 0; j < n[1]; ++j)
      for (std::int64_t i = 0; i < n[0]; ++i) {
        if (!at(i, j, k)) continue;
        const bool x = at(i + 1, j, k), y = at(i, j + 1, k), z = at(i, j, k + 1);
        const bool xy = x && y && at(i + 1, j + 1, k), xz = x && z && at(i + 1, j, k + 1),
                   yz = y && z && at(i, j + 1, k + 1);
        v += 1;
        e += x + y + z;
        f += xy + xz + yz;
        c += xy && xz && yz && at(i + 1, j + 1, k + 1);
      }
  return components(m, 6, seen) - (v - e + f - c);
}

}  // namespace psm
