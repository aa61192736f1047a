// Voxel topology of the mask fallback; see voxel_topology.h. Flood fills go by runs along i (the background of a closed
// organ mask is most of its grid), the Euler count by padded rows in slabs of k on the workers.
#include "stages/assemble/voxel_topology.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <deque>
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

//! The 3x3x3 neighbourhood as bits, position (di + 1) + 3 (dj + 1) + 9 (dk + 1); the centre is bit 13.
constexpr int kCentre = 13;

struct NeighbourTables {
  std::array<std::uint32_t, 27> adj26{}, adj6{};  //!< the positions 26- / 6-adjacent to each position
  std::uint32_t n18 = 0, n6 = 0;                  //!< the 18- and 6-neighbours of the centre
  NeighbourTables() {
    for (int p = 0; p < 27; ++p)
      for (int q = 0; q < 27; ++q) {
        if (p == q) continue;
        const int d[3] = {std::abs(p % 3 - q % 3), std::abs(p / 3 % 3 - q / 3 % 3), std::abs(p / 9 - q / 9)};
        if (d[0] <= 1 && d[1] <= 1 && d[2] <= 1) adj26[p] |= 1u << q;
        if (d[0] + d[1] + d[2] == 1) adj6[p] |= 1u << q;
      }
    for (int q = 0; q < 27; ++q) {
      const int d = std::abs(q % 3 - 1) + std::abs(q / 3 % 3 - 1) + std::abs(q / 9 - 1);
      if (d >= 1 && d <= 2) n18 |= 1u << q;
      if (d == 1) n6 |= 1u << q;
    }
  }
};

//! The component of `set` that holds the lowest bit of `seed`, by the adjacency `adj`.
std::uint32_t component_of(std::uint32_t seed, std::uint32_t set, const std::array<std::uint32_t, 27>& adj) {
  std::uint32_t comp = seed & (~seed + 1u), frontier = comp;
  while (frontier) {
    std::uint32_t next = 0;
    for (std::uint32_t f = frontier; f; f &= f - 1u) next |= adj[static_cast<std::size_t>(__builtin_ctz(f))];
    frontier = next & set & ~comp;
    comp |= frontier;
  }
  return comp;
}

//! Whether the centre of a 3x3x3 foreground pattern is simple for (26, 6) topology: its foreground neighbours form
//! one 26-component, and its background 18-neighbours one 6-component (within them) that touches the centre's faces.
bool is_simple(std::uint32_t pattern, const NeighbourTables& t) {
  const std::uint32_t fg = pattern & ~(1u << kCentre) & ((1u << 27) - 1u);
  if (!fg || component_of(fg, fg, t.adj26) != fg) return false;
  const std::uint32_t bg = ~pattern & t.n18;
  const std::uint32_t faces = bg & t.n6;
  if (!faces) return false;
  const std::uint32_t comp = component_of(faces, bg, t.adj6);
  return (faces & ~comp) == 0;
}

}  // namespace

std::int64_t thin_closing_fill(Mask& m, const Mask& keep, int thicken, VoxelScratch& scratch) {
  if (!(m.grid.size == keep.grid.size) || m.voxels.size() != keep.voxels.size())
    throw InvalidInput("thin_closing_fill: the mask and the kept mask are on different grids");
  if (thicken < 0) throw InvalidInput("thin_closing_fill: thicken " + std::to_string(thicken) + " < 0");
  static const NeighbourTables tables;
  const Index3 n = m.grid.size;
  const std::int64_t sj = n[0], sk = n[0] * n[1];
  // flags: 1 = in m before thinning, 2 = queued
  std::vector<std::uint8_t>& flags = scratch.reached;
  flags.assign(m.voxels.size(), 0);
  for (std::size_t l = 0; l < m.voxels.size(); ++l) {
    if (keep.voxels[l] && !m.voxels[l])
      throw InvalidInput("thin_closing_fill: the kept mask is not inside the closed mask");
    flags[l] = m.voxels[l] ? 1 : 0;
  }
  const auto inner = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    return i > 0 && j > 0 && k > 0 && i < n[0] - 1 && j < n[1] - 1 && k < n[2] - 1;
  };
  const auto pattern = [&](std::size_t l) {
    std::uint32_t p = 0;
    int b = 0;
    for (std::int64_t dk = -1; dk <= 1; ++dk)
      for (std::int64_t dj = -1; dj <= 1; ++dj)
        for (std::int64_t di = -1; di <= 1; ++di, ++b)
          if (m.voxels[static_cast<std::size_t>(static_cast<std::int64_t>(l) + di + dj * sj + dk * sk)]) p |= 1u << b;
    return p;
  };
  // The fill voxels 6-adjacent to the background, in grid order; removing one queues its fill neighbours, so the
  // removal goes inward from the background like an erosion that stops at what the topology needs.
  std::deque<std::size_t> queue;
  for (std::int64_t k = 1; k + 1 < n[2]; ++k)
    for (std::int64_t j = 1; j + 1 < n[1]; ++j)
      for (std::int64_t i = 1; i + 1 < n[0]; ++i) {
        const auto l = static_cast<std::size_t>(i + j * sj + k * sk);
        if (!m.voxels[l] || keep.voxels[l]) continue;
        if (!m.voxels[l - 1] || !m.voxels[l + 1] || !m.voxels[l - sj] || !m.voxels[l + sj] || !m.voxels[l - sk] ||
            !m.voxels[l + sk])
          queue.push_back(l), flags[l] |= 2;
      }
  while (!queue.empty()) {
    const std::size_t l = queue.front();
    queue.pop_front();
    flags[l] &= static_cast<std::uint8_t>(~2);
    if (!m.voxels[l] || !is_simple(pattern(l), tables)) continue;
    m.voxels[l] = 0;
    for (std::int64_t dk = -1; dk <= 1; ++dk)
      for (std::int64_t dj = -1; dj <= 1; ++dj)
        for (std::int64_t di = -1; di <= 1; ++di) {
          const auto q = static_cast<std::size_t>(static_cast<std::int64_t>(l) + di + dj * sj + dk * sk);
          const std::int64_t k = static_cast<std::int64_t>(q) / sk, j = static_cast<std::int64_t>(q) % sk / sj,
                             i = static_cast<std::int64_t>(q) % sj;
          if (m.voxels[q] && !keep.voxels[q] && !(flags[q] & 2) && inner(i, j, k)) queue.push_back(q), flags[q] |= 2;
        }
  }
  // Grow what is left of the fill by `thicken` layers of 26-neighbours that were in m, each added only when simple, so
  // that the growth keeps the topology too. (A plain dilation of the sheets bridges the slits beside them, which the
  // blurred level then keeps as handles: MR01, MR02 and MR05's livers, 2026-12-25.)
  std::vector<std::size_t> front;
  for (std::size_t l = 0; l < m.voxels.size(); ++l)
    if (m.voxels[l] && !keep.voxels[l]) front.push_back(l);
  std::int64_t left = static_cast<std::int64_t>(front.size());
  for (int layer = 0; layer < thicken && !front.empty(); ++layer) {
    std::vector<std::size_t> next;
    for (const std::size_t l : front) {
      const std::int64_t k = static_cast<std::int64_t>(l) / sk, j = static_cast<std::int64_t>(l) % sk / sj,
                         i = static_cast<std::int64_t>(l) % sj;
      if (!inner(i, j, k)) continue;
      for (std::int64_t dk = -1; dk <= 1; ++dk)
        for (std::int64_t dj = -1; dj <= 1; ++dj)
          for (std::int64_t di = -1; di <= 1; ++di) {
            const auto q = static_cast<std::size_t>(static_cast<std::int64_t>(l) + di + dj * sj + dk * sk);
            if (!(flags[q] & 1) || m.voxels[q]) continue;
            const std::int64_t qk = static_cast<std::int64_t>(q) / sk, qj = static_cast<std::int64_t>(q) % sk / sj,
                               qi = static_cast<std::int64_t>(q) % sj;
            if (inner(qi, qj, qk) && is_simple(pattern(q), tables)) m.voxels[q] = 1, next.push_back(q);
          }
    }
    left += static_cast<std::int64_t>(next.size());
    front = std::move(next);
  }
  return left;
}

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
