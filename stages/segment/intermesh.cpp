// Inter-mesh crossing detection with per-mesh-pair hash grids; see intermesh.h for the search-radius argument.
#include "stages/segment/intermesh.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <string>
#include <tuple>
#include <utility>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"

namespace psm {
namespace {

using Cell = std::array<std::int64_t, 3>;

struct Box {
  Vec3 lo{0, 0, 0}, hi{0, 0, 0};
  bool contains_grown(const Vec3& p, double r) const {
    for (int a = 0; a < 3; ++a)
      if (p[a] < lo[a] - r || p[a] > hi[a] + r) return false;
    return true;
  }
  bool overlaps_grown(const Box& o, double r) const {
    for (int a = 0; a < 3; ++a)
      if (hi[a] + r < o.lo[a] || o.hi[a] + r < lo[a]) return false;
    return true;
  }
};

struct MeshSummary {
  Box box;                //!< AABB of the after positions
  double max_step = 0.0;  //!< largest |after - before|
};

//! One overlapping mesh pair: B's candidate vertices in a sorted cell list, A's candidate vertices to query.
struct PairGrid {
  std::int32_t a = -1, b = -1;
  double r = 0.0, cell = 1.0;
  Vec3 origin{0, 0, 0};
  std::vector<std::pair<Cell, std::int32_t>> b_cells;  //!< sorted by (cell, vertex)
  std::vector<std::int32_t> a_query;                   //!< ascending
  Cell cell_of(const Vec3& p) const {
    return {static_cast<std::int64_t>(std::floor((p[0] - origin[0]) / cell)),
            static_cast<std::int64_t>(std::floor((p[1] - origin[1]) / cell)),
            static_cast<std::int64_t>(std::floor((p[2] - origin[2]) / cell))};
  }
};

struct WorkItem {
  std::size_t pair = 0;
  std::size_t begin = 0, end = 0;                                //!< range of a_query
  std::vector<std::pair<std::int32_t, std::int32_t>> crossings;  //!< (vertex in a, vertex in b)
  std::int64_t candidates = 0;
};

bool is_static(const MeshMotion& m, std::int32_t v) {
  return !m.is_static.empty() && m.is_static[static_cast<std::size_t>(v)] != 0;
}

void validate(const std::vector<MeshMotion>& meshes, const InterMeshOptions& o) {
  const char* fn = "detect_intermesh_crossings";
  if (!(o.tau >= -1.0 && o.tau <= 0.0))
    throw InvalidInput(std::string(fn) + ": tau = " + std::to_string(o.tau) + " is outside [-1, 0]");
  if (!(o.epsilon_mm >= 0.0) || !std::isfinite(o.epsilon_mm))
    throw InvalidInput(std::string(fn) + ": epsilon_mm = " + std::to_string(o.epsilon_mm) + " must be finite, >= 0");
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const MeshMotion& mm = meshes[m];
    const std::size_t n = mm.before_lps_mm.size();
    const bool ok = mm.after_lps_mm.size() == n &&
                    (mm.first_constrained_lps_mm.empty() || mm.first_constrained_lps_mm.size() == n) &&
                    (mm.is_static.empty() || mm.is_static.size() == n);
    if (!ok)
      throw InvalidInput(std::string(fn) + ": mesh " + std::to_string(m) + " has spans of different sizes (before " +
                         std::to_string(n) + ", after " + std::to_string(mm.after_lps_mm.size()) + ")");
    for (std::size_t v = 0; v < n; ++v)
      if (!all_finite(mm.before_lps_mm[v]) || !all_finite(mm.after_lps_mm[v]) ||
          (!mm.first_constrained_lps_mm.empty() && !all_finite(mm.first_constrained_lps_mm[v])))
        throw InvalidInput(std::string(fn) + ": mesh " + std::to_string(m) + " vertex " + std::to_string(v) +
                           " has a non-finite position");
  }
}

MeshSummary summarise(const MeshMotion& m) {
  MeshSummary s;
  if (m.after_lps_mm.empty()) return s;
  s.box.lo = s.box.hi = m.after_lps_mm[0];
  for (std::size_t v = 0; v < m.after_lps_mm.size(); ++v) {
    const Vec3& p = m.after_lps_mm[v];
    for (int a = 0; a < 3; ++a) {
      s.box.lo[a] = std::min(s.box.lo[a], p[a]);
      s.box.hi[a] = std::max(s.box.hi[a], p[a]);
    }
    s.max_step = std::max(s.max_step, norm(p - m.before_lps_mm[v]));
  }
  return s;
}

void build_grid(PairGrid& g, const std::vector<MeshMotion>& meshes, const std::vector<MeshSummary>& sums) {
  const MeshMotion &A = meshes[static_cast<std::size_t>(g.a)], &B = meshes[static_cast<std::size_t>(g.b)];
  const Box &boxA = sums[static_cast<std::size_t>(g.a)].box, &boxB = sums[static_cast<std::size_t>(g.b)].box;
  g.cell = g.r > 0.0 ? g.r : 1.0;
  g.origin = boxB.lo;
  for (std::size_t v = 0; v < B.after_lps_mm.size(); ++v)
    if (boxA.contains_grown(B.after_lps_mm[v], g.r))
      g.b_cells.emplace_back(g.cell_of(B.after_lps_mm[v]), static_cast<std::int32_t>(v));
  std::sort(g.b_cells.begin(), g.b_cells.end());
  if (g.b_cells.empty()) return;
  for (std::size_t v = 0; v < A.after_lps_mm.size(); ++v)
    if (boxB.contains_grown(A.after_lps_mm[v], g.r)) g.a_query.push_back(static_cast<std::int32_t>(v));
}

//! The crossing test of METHOD.md §3 step 7 on d0 = v_i - v_j, d1 = v_new_i - v_new_j.
bool crossed(const Vec3& d0, const Vec3& d1, double tau) {
  const double n0 = norm(d0), n1 = norm(d1);
  if (n0 == 0.0 || n1 == 0.0) return true;
  return dot(d1, d0) / (n1 * n0) <= tau;
}

void run_item(WorkItem& item, const PairGrid& g, const std::vector<MeshMotion>& meshes, double tau) {
  const MeshMotion &A = meshes[static_cast<std::size_t>(g.a)], &B = meshes[static_cast<std::size_t>(g.b)];
  const double r2 = g.r * g.r;
  for (std::size_t q = item.begin; q < item.end; ++q) {
    const std::int32_t i = g.a_query[q];
    const Vec3& ai = A.after_lps_mm[static_cast<std::size_t>(i)];
    const bool i_static = is_static(A, i);
    const Cell c = g.cell_of(ai);
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          const Cell n{c[0] + dx, c[1] + dy, c[2] + dz};
          auto it = std::lower_bound(g.b_cells.begin(), g.b_cells.end(), std::make_pair(n, std::int32_t{-1}));
          for (; it != g.b_cells.end() && it->first == n; ++it) {
            const std::int32_t j = it->second;
            if (i_static && is_static(B, j)) continue;
            const Vec3 d1 = ai - B.after_lps_mm[static_cast<std::size_t>(j)];
            if (dot(d1, d1) > r2) continue;
            ++item.candidates;
            const Vec3 d0 = A.before_lps_mm[static_cast<std::size_t>(i)] - B.before_lps_mm[static_cast<std::size_t>(j)];
            if (crossed(d0, d1, tau)) item.crossings.emplace_back(i, j);
          }
        }
  }
}

}  // namespace

InterMeshResult detect_intermesh_crossings(const std::vector<MeshMotion>& meshes, const InterMeshOptions& options) {
  validate(meshes, options);
  InterMeshResult res;
  res.newly_static.resize(meshes.size());
  std::vector<MeshSummary> sums;
  sums.reserve(meshes.size());
  for (const auto& m : meshes) sums.push_back(summarise(m));

  std::vector<PairGrid> grids;
  for (std::size_t a = 0; a < meshes.size(); ++a)
    for (std::size_t b = a + 1; b < meshes.size(); ++b) {
      if (meshes[a].after_lps_mm.empty() || meshes[b].after_lps_mm.empty()) continue;
      // Slightly inflated so that rounding in the bound of the header comment never drops a passing pair.
      const double r = (sums[a].max_step + sums[b].max_step) * (1.0 + 1e-12) + options.epsilon_mm;
      if (!sums[a].box.overlaps_grown(sums[b].box, r)) continue;
      PairGrid g;
      g.a = static_cast<std::int32_t>(a);
      g.b = static_cast<std::int32_t>(b);
      g.r = r;
      grids.push_back(std::move(g));
    }
  res.mesh_pairs_tested = static_cast<std::int64_t>(grids.size());

  std::atomic<bool> stop{false};
  const int grid_threads = resolve_threads(options.threads, static_cast<std::int64_t>(grids.size()));
  run_workers(grid_threads, stop, [&](int t) {
    for (std::size_t p = static_cast<std::size_t>(t); p < grids.size(); p += static_cast<std::size_t>(grid_threads))
      build_grid(grids[p], meshes, sums);
  });

  constexpr std::size_t kChunk = 2048;  // A vertices per work item
  std::vector<WorkItem> items;
  for (std::size_t p = 0; p < grids.size(); ++p)
    for (std::size_t s = 0; s < grids[p].a_query.size(); s += kChunk)
      items.push_back(WorkItem{p, s, std::min(s + kChunk, grids[p].a_query.size()), {}, 0});
  const int threads = resolve_threads(options.threads, static_cast<std::int64_t>(items.size()));
  run_workers(threads, stop, [&](int t) {
    for (std::size_t w = static_cast<std::size_t>(t); w < items.size(); w += static_cast<std::size_t>(threads))
      run_item(items[w], grids[items[w].pair], meshes, options.tau);
  });

  // Serial merge in item order: identical for any thread count.
  std::vector<std::vector<std::uint8_t>> marked(meshes.size());
  for (std::size_t m = 0; m < meshes.size(); ++m) marked[m].assign(meshes[m].before_lps_mm.size(), 0);
  for (const WorkItem& item : items) {
    const PairGrid& g = grids[item.pair];
    const MeshMotion &A = meshes[static_cast<std::size_t>(g.a)], &B = meshes[static_cast<std::size_t>(g.b)];
    res.candidate_pairs += item.candidates;
    res.crossing_pairs += static_cast<std::int64_t>(item.crossings.size());
    for (const auto& [i, j] : item.crossings) {
      if (!is_static(A, i)) marked[static_cast<std::size_t>(g.a)][static_cast<std::size_t>(i)] = 1;
      if (!is_static(B, j)) marked[static_cast<std::size_t>(g.b)][static_cast<std::size_t>(j)] = 1;
      if (A.organ != B.organ) res.contacts.push_back(ContactPair{g.a, i, g.b, j});
    }
  }
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const MeshMotion& mm = meshes[m];
    for (std::size_t v = 0; v < marked[m].size(); ++v) {
      if (!marked[m][v]) continue;
      const Vec3& p = mm.first_constrained_lps_mm.empty() ? mm.before_lps_mm[v] : mm.first_constrained_lps_mm[v];
      res.newly_static[m].push_back(StaticVertex{static_cast<std::int32_t>(v), p});
    }
    res.newly_static_count += static_cast<std::int64_t>(res.newly_static[m].size());
  }
  std::sort(res.contacts.begin(), res.contacts.end(), [](const ContactPair& x, const ContactPair& y) {
    return std::tie(x.mesh_a, x.vertex_a, x.mesh_b, x.vertex_b) < std::tie(y.mesh_a, y.vertex_a, y.mesh_b, y.vertex_b);
  });
  return res;
}

}  // namespace psm
