// Loop pairing and the zipper; see zipper.h.
#include "stages/assemble/zipper.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "pipeline/errors.h"

namespace psm {

LoopPairing pair_loops(const std::vector<Vec3>& positions, const std::vector<BoundaryLoop>& loops,
                       const AssembleOptions& options) {
  const std::size_t n = loops.size();
  for (const BoundaryLoop& l : loops)
    for (std::int32_t v : l.vertices)
      if (v < 0 || static_cast<std::size_t>(v) >= positions.size())
        throw InvalidInput("pair_loops: vertex index " + std::to_string(v) + " out of range");
  // mean[l][m]: mean distance from l's vertices to the nearest vertex of m; share[l][m]: share of l's vertices whose
  // nearest foreign loop vertex lies on m.
  std::vector<std::vector<double>> mean(n, std::vector<double>(n, std::numeric_limits<double>::infinity()));
  std::vector<std::vector<double>> share(n, std::vector<double>(n, 0.0));
  for (std::size_t l = 0; l < n; ++l) {
    const auto& L = loops[l].vertices;
    if (L.empty()) continue;
    std::vector<double> sum(n, 0.0);
    for (std::int32_t v : L) {
      double best = std::numeric_limits<double>::infinity();
      std::size_t owner = n;
      for (std::size_t m = 0; m < n; ++m) {
        if (loops[m].mesh == loops[l].mesh) continue;
        double d_m = std::numeric_limits<double>::infinity();
        for (std::int32_t w : loops[m].vertices)
          d_m = std::min(d_m, norm(positions[static_cast<std::size_t>(v)] - positions[static_cast<std::size_t>(w)]));
        sum[m] += d_m;
        if (d_m < best) best = d_m, owner = m;
      }
      if (owner < n) share[l][owner] += 1.0 / static_cast<double>(L.size());
    }
    for (std::size_t m = 0; m < n; ++m)
      if (loops[m].mesh != loops[l].mesh && !loops[m].vertices.empty())
        mean[l][m] = sum[m] / static_cast<double>(L.size());
  }
  std::vector<std::int32_t> best(n, -1);
  for (std::size_t l = 0; l < n; ++l)
    for (std::size_t m = 0; m < n; ++m)
      if (share[l][m] > 0 && (best[l] < 0 || share[l][m] > share[l][static_cast<std::size_t>(best[l])]))
        best[l] = static_cast<std::int32_t>(m);
  LoopPairing r;
  std::vector<std::uint8_t> paired(n, 0);
  for (std::size_t l = 0; l < n; ++l) {
    const std::int32_t m = best[l];
    if (m < 0 || static_cast<std::size_t>(m) <= l || best[static_cast<std::size_t>(m)] != static_cast<std::int32_t>(l))
      continue;
    const auto mm = static_cast<std::size_t>(m);
    if (share[l][mm] < options.min_pair_share || share[mm][l] < options.min_pair_share) continue;
    if (mean[l][mm] > options.max_pair_distance_mm || mean[mm][l] > options.max_pair_distance_mm) continue;
    r.pairs.emplace_back(static_cast<std::int32_t>(l), m);
    paired[l] = paired[mm] = 1;
  }
  for (std::size_t l = 0; l < n; ++l) {
    if (paired[l]) continue;
    r.unpaired.push_back(static_cast<std::int32_t>(l));
    std::string why = "loop " + std::to_string(l) + " of mesh " + std::to_string(loops[l].mesh) + " (" +
                      std::to_string(loops[l].vertices.size()) + " vertices): ";
    const std::int32_t m = best[l];
    if (m < 0) {
      why += "no loop of another mesh";
    } else {
      const auto mm = static_cast<std::size_t>(m);
      why += "best match loop " + std::to_string(m) + " of mesh " + std::to_string(loops[mm].mesh) + ", share " +
             std::to_string(share[l][mm]) + " / " + std::to_string(share[mm][l]) + ", mean distance " +
             std::to_string(mean[l][mm]) + " mm" +
             (best[mm] != static_cast<std::int32_t>(l) ? ", not mutual (a junction of 3+ meshes?)" : "");
    }
    r.problems.push_back(why);
  }
  return r;
}

std::vector<Triangle> zip_loops(const std::vector<Vec3>& positions, const std::vector<std::int32_t>& a,
                                const std::vector<std::int32_t>& b) {
  if (a.size() < 3 || b.size() < 3)
    throw InvalidInput("zip_loops: loops of " + std::to_string(a.size()) + " and " + std::to_string(b.size()) +
                       " vertices (need >= 3 each)");
  const std::size_t n = a.size(), m = b.size();
  auto P = [&](std::int32_t v) { return positions.at(static_cast<std::size_t>(v)); };
  // B reversed, so that both loops run the same way around the band.
  std::vector<std::int32_t> br(b.rbegin(), b.rend());
  std::size_t i0 = 0, k0 = 0;
  double dmin = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t k = 0; k < m; ++k) {
      const double d = norm(P(a[i]) - P(br[k]));
      if (d < dmin) dmin = d, i0 = i, k0 = k;
    }
  // Both loops once around from the closest pair back to it: open chains whose first and last vertices coincide.
  std::vector<std::int32_t> A(n + 1), Bf(m + 1);
  for (std::size_t i = 0; i <= n; ++i) A[i] = a[(i0 + i) % n];
  for (std::size_t k = 0; k <= m; ++k) Bf[k] = br[(k0 + k) % m];
  return zip_chains(positions, A, {Bf.rbegin(), Bf.rend()});  // zip_chains takes b in its own orientation
}

std::vector<Triangle> zip_chains(const std::vector<Vec3>& positions, const std::vector<std::int32_t>& a,
                                 const std::vector<std::int32_t>& b) {
  if (a.empty() || b.empty())
    throw InvalidInput("zip_chains: chains of " + std::to_string(a.size()) + " and " + std::to_string(b.size()) +
                       " vertices (need >= 1 each)");
  auto P = [&](std::int32_t v) { return positions.at(static_cast<std::size_t>(v)); };
  const std::vector<std::int32_t> br(b.rbegin(), b.rend());  // b reversed: runs along with a
  const std::size_t n = a.size() - 1, m = br.size() - 1;     // edges of each chain
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::vector<double> cost((n + 1) * (m + 1), kInf);
  std::vector<std::uint8_t> from((n + 1) * (m + 1), 0);  // 1 = came by advancing a, 2 = by advancing b
  auto at = [&](std::size_t i, std::size_t k) { return i * (m + 1) + k; };
  cost[at(0, 0)] = 0;
  for (std::size_t i = 0; i <= n; ++i)
    for (std::size_t k = 0; k <= m; ++k) {
      const double c = cost[at(i, k)];
      if (c == kInf) continue;
      if (i < n) {
        const double d = c + norm(P(a[i + 1]) - P(br[k]));
        if (d < cost[at(i + 1, k)]) cost[at(i + 1, k)] = d, from[at(i + 1, k)] = 1;
      }
      if (k < m) {
        const double d = c + norm(P(a[i]) - P(br[k + 1]));
        if (d < cost[at(i, k + 1)]) cost[at(i, k + 1)] = d, from[at(i, k + 1)] = 2;
      }
    }
  std::vector<Triangle> band;
  for (std::size_t i = n, k = m; i > 0 || k > 0;) {
    if (from[at(i, k)] == 1) {
      --i;  // holds a(i + 1) -> a(i), the reversed a edge
      band.push_back({a[i + 1], a[i], br[k]});
    } else {
      --k;  // holds br(k) -> br(k + 1), the reversed b edge
      band.push_back({br[k], br[k + 1], a[i]});
    }
  }
  std::reverse(band.begin(), band.end());
  return band;
}

}  // namespace psm
