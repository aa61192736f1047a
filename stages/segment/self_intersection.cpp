// Self-intersection avoidance with a uniform hash grid; see self_intersection.h. The grid holds every v_k and every
// v'_k (owner k); a query visits the cells of the ball's bounding box. Work is split into fixed chunks of vertices i
// pulled by the workers; each chunk's pairs are stored by chunk index and merged in order, so the output is identical
// for any thread count.
#include "stages/segment/self_intersection.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <string>
#include <unordered_map>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"

namespace psm {
namespace {

constexpr std::int64_t kChunk = 512;          // vertices i per work item
constexpr double kMaxCellsPerAxis = 1 << 20;  // keeps the packed 3 x 21-bit cell key exact

double median(std::vector<double> x) {
  if (x.empty()) return 0.0;
  const auto mid = x.begin() + static_cast<std::ptrdiff_t>(x.size() / 2);
  std::nth_element(x.begin(), mid, x.end());
  return *mid;
}

//! The points (v_k and v'_k) bucketed by cell. A dense table of cell offsets when the grid has at most
//! kDenseCellsPerPoint cells per point (the usual case: a mesh's box at the median ball radius), else a hash map; the
//! points are stored in cell order, so a query reads each cell's points contiguously.
struct HashGrid {
  static constexpr double kDenseCellsPerPoint = 16;

  Vec3 lo{0, 0, 0};
  double h = 1.0;
  std::array<std::int64_t, 3> dims{1, 1, 1};
  std::vector<Vec3> points;          // input, then in cell order
  std::vector<std::int32_t> owner;   // input, then in cell order
  bool dense = false;
  std::vector<std::int32_t> start;   // dense: per linear cell index (+1), offsets into points
  std::unordered_map<std::uint64_t, std::pair<std::int32_t, std::int32_t>> cells;  // sparse: key -> [begin, end)

  std::int64_t cell_coord(double x, int axis) const {
    // floor, clamped to the grid (truncating the clamped, non-negative value is the floor, without a libm call)
    return static_cast<std::int64_t>(std::clamp((x - lo[axis]) / h, 0.0, static_cast<double>(dims[axis] - 1)));
  }
  std::uint64_t key(std::int64_t x, std::int64_t y, std::int64_t z) const {
    if (dense) return static_cast<std::uint64_t>(x + dims[0] * (y + dims[1] * z));
    return (static_cast<std::uint64_t>(x) << 42) | (static_cast<std::uint64_t>(y) << 21) |
           static_cast<std::uint64_t>(z);
  }
  //! [begin, end) of the points of cell (x, y, z); empty when it holds none.
  std::pair<std::int32_t, std::int32_t> range(std::int64_t x, std::int64_t y, std::int64_t z) const {
    const std::uint64_t k = key(x, y, z);
    if (dense) return {start[k], start[k + 1]};
    const auto it = cells.find(k);
    return it == cells.end() ? std::pair<std::int32_t, std::int32_t>{0, 0} : it->second;
  }

  void build(double cell) {
    Vec3 hi = points.front();
    lo = points.front();
    for (const auto& p : points)
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], p[a]);
        hi[a] = std::max(hi[a], p[a]);
      }
    h = cell;
    for (int a = 0; a < 3; ++a) h = std::max(h, (hi[a] - lo[a]) / (kMaxCellsPerAxis - 1));
    for (int a = 0; a < 3; ++a) dims[a] = static_cast<std::int64_t>(std::floor((hi[a] - lo[a]) / h)) + 1;
    const double n_cells = static_cast<double>(dims[0]) * static_cast<double>(dims[1]) * static_cast<double>(dims[2]);
    dense = n_cells <= kDenseCellsPerPoint * static_cast<double>(points.size());
    std::vector<std::uint64_t> keys(points.size());
    for (std::size_t p = 0; p < points.size(); ++p)
      keys[p] = key(cell_coord(points[p][0], 0), cell_coord(points[p][1], 1), cell_coord(points[p][2], 2));
    std::vector<std::int32_t> order(points.size());
    if (dense) {  // counting sort by cell (stable: ascending point index within a cell)
      start.assign(static_cast<std::size_t>(n_cells) + 1, 0);
      for (std::uint64_t k : keys) ++start[k + 1];
      for (std::size_t c = 0; c + 1 < start.size(); ++c) start[c + 1] += start[c];
      std::vector<std::int32_t> cursor(start.begin(), start.end() - 1);
      for (std::size_t p = 0; p < points.size(); ++p)
        order[static_cast<std::size_t>(cursor[keys[p]]++)] = static_cast<std::int32_t>(p);
    } else {
      for (std::size_t p = 0; p < points.size(); ++p) order[p] = static_cast<std::int32_t>(p);
      std::sort(order.begin(), order.end(),
                [&](std::int32_t a, std::int32_t b) { return keys[a] != keys[b] ? keys[a] < keys[b] : a < b; });
      cells.reserve(points.size());
      for (std::size_t b = 0; b < order.size();) {
        std::size_t e = b;
        while (e < order.size() && keys[order[e]] == keys[order[b]]) ++e;
        cells.emplace(keys[order[b]], std::pair{static_cast<std::int32_t>(b), static_cast<std::int32_t>(e)});
        b = e;
      }
    }
    std::vector<Vec3> sorted_points(points.size());
    std::vector<std::int32_t> sorted_owner(points.size());
    for (std::size_t q = 0; q < order.size(); ++q) {
      sorted_points[q] = points[static_cast<std::size_t>(order[q])];
      sorted_owner[q] = owner[static_cast<std::size_t>(order[q])];
    }
    points.swap(sorted_points);
    owner.swap(sorted_owner);
  }
};

}  // namespace

SelfIntersectionResult find_self_intersections(const QuadSphere& sphere, const MeshState& state,
                                               const SelfIntersectionOptions& options) {
  validate_mesh_state(sphere, state, "find_self_intersections");
  if (!(options.tau >= -1.0 && options.tau < 1.0))
    throw InvalidInput("find_self_intersections: tau must be in [-1, 1), got " + std::to_string(options.tau));
  if (!(options.cell_size_mm >= 0.0) || !std::isfinite(options.cell_size_mm))
    throw InvalidInput("find_self_intersections: cell_size_mm must be finite and >= 0, got " +
                       std::to_string(options.cell_size_mm));
  if (options.threads < 0)
    throw InvalidInput("find_self_intersections: threads must be >= 0, got " + std::to_string(options.threads));

  const auto n = static_cast<std::int32_t>(state.positions.size());
  const auto& V = state.positions;
  auto casts_ball = [&](std::int32_t i) { return state.targets[i] && state.labels[i] != VertexLabel::Static; };
  auto target_or_position = [&](std::int32_t k) -> const Vec3& { return state.targets[k] ? *state.targets[k] : V[k]; };

  SelfIntersectionResult result;
  std::vector<double> radii;
  for (std::int32_t i = 0; i < n; ++i)
    if (casts_ball(i)) {
      const double r = norm(*state.targets[i] - V[i]);
      if (r > 0) radii.push_back(r);
    }
  if (radii.empty()) return result;
  double cell = options.cell_size_mm;
  if (cell == 0.0) {
    std::vector<double> edges;
    edges.reserve(2 * static_cast<std::size_t>(n));
    for (std::int32_t i = 0; i < n; ++i)
      for (std::int32_t j : sphere.neighbours[i])
        if (j > i) edges.push_back(norm(V[i] - V[j]));
    cell = std::max(median(std::move(radii)), median(std::move(edges)));
    if (!(cell > 0)) cell = 1.0;  // degenerate mesh (all positions equal): any cell works
  }

  HashGrid grid;
  grid.points.reserve(2 * static_cast<std::size_t>(n));
  for (std::int32_t k = 0; k < n; ++k) {
    grid.points.push_back(V[k]);
    grid.owner.push_back(k);
    if (state.targets[k] && *state.targets[k] != V[k]) {
      grid.points.push_back(*state.targets[k]);
      grid.owner.push_back(k);
    }
  }
  grid.build(cell);
  result.cell_size_mm = grid.h;

  const std::int64_t chunks = (n + kChunk - 1) / kChunk;
  std::vector<std::vector<std::pair<std::int32_t, std::int32_t>>> chunk_pairs(static_cast<std::size_t>(chunks));
  std::vector<std::int64_t> chunk_tested(static_cast<std::size_t>(chunks), 0);
  std::atomic<std::int64_t> next{0};
  std::atomic<bool> stop{false};
  const int threads = resolve_threads(options.threads, chunks);
  const auto total_points = static_cast<std::int64_t>(grid.points.size());

  run_workers(threads, stop, [&](int) {
    std::vector<std::int32_t> stamp(static_cast<std::size_t>(n), -1);  // last i that tested k
    std::vector<std::int32_t> found;
    for (std::int64_t c = next++; c < chunks && !stop; c = next++) {
      auto& out = chunk_pairs[static_cast<std::size_t>(c)];
      std::int64_t tested = 0;
      const auto end = static_cast<std::int32_t>(std::min<std::int64_t>(n, (c + 1) * kChunk));
      for (auto i = static_cast<std::int32_t>(c * kChunk); i < end; ++i) {
        if (!casts_ball(i)) continue;
        const Vec3& vi = V[i];
        const Vec3& ti = *state.targets[i];
        const Vec3 P = ti - vi;
        const double r2 = dot(P, P);
        if (!(r2 > 0)) continue;
        const double r = std::sqrt(r2);
        stamp[i] = i;
        for (std::int32_t j : sphere.neighbours[i]) stamp[j] = i;
        found.clear();
        auto visit = [&](std::int32_t p) {
          const std::int32_t k = grid.owner[p];
          if (stamp[k] == i) return;
          const Vec3 d = grid.points[p] - vi;
          if (!(dot(d, d) < r2)) return;
          stamp[k] = i;
          ++tested;
          if (is_flipping_pair(vi, V[k], ti, target_or_position(k), options.tau)) found.push_back(k);
        };
        std::array<std::int64_t, 3> lo{}, hi{};
        double box_cells = 1;
        for (int a = 0; a < 3; ++a) {
          lo[a] = grid.cell_coord(vi[a] - r, a);
          hi[a] = grid.cell_coord(vi[a] + r, a);
          box_cells *= static_cast<double>(hi[a] - lo[a] + 1);
        }
        if (box_cells > static_cast<double>(total_points)) {
          for (std::int32_t p = 0; p < total_points; ++p) visit(p);
        } else {
          for (std::int64_t z = lo[2]; z <= hi[2]; ++z)
            for (std::int64_t y = lo[1]; y <= hi[1]; ++y) {
              if (grid.dense) {  // a row of cells along x is one run of points
                const auto b = grid.range(lo[0], y, z).first, e = grid.range(hi[0], y, z).second;
                for (std::int32_t q = b; q < e; ++q) visit(q);
                continue;
              }
              for (std::int64_t x = lo[0]; x <= hi[0]; ++x) {
                const auto [b, e] = grid.range(x, y, z);
                for (std::int32_t q = b; q < e; ++q) visit(q);
              }
            }
        }
        std::sort(found.begin(), found.end());
        for (std::int32_t k : found) out.emplace_back(i, k);
      }
      chunk_tested[static_cast<std::size_t>(c)] = tested;
    }
  });

  std::vector<std::uint8_t> marked(static_cast<std::size_t>(n), 0);
  for (std::int64_t c = 0; c < chunks; ++c) {
    result.candidates_tested += chunk_tested[static_cast<std::size_t>(c)];
    for (const auto& pr : chunk_pairs[static_cast<std::size_t>(c)]) {
      result.pairs.push_back(pr);
      marked[pr.first] = 1;
      if (options.marking == IntersectionMarking::BothEnds && state.labels[pr.second] != VertexLabel::Static)
        marked[pr.second] = 1;
    }
  }
  for (std::int32_t v = 0; v < n; ++v)
    if (marked[v]) result.vertices.push_back(v);
  return result;
}

MeshState mark_mesh_intersecting(const MeshState& state, const std::vector<std::int32_t>& vertices) {
  MeshState out = state;
  for (std::int32_t v : vertices) {
    if (v < 0 || static_cast<std::size_t>(v) >= state.labels.size() || state.targets.size() != state.labels.size())
      throw InvalidInput("mark_mesh_intersecting: vertex " + std::to_string(v) + " out of range for " +
                         std::to_string(state.labels.size()) + " vertices");
    if (out.labels[v] == VertexLabel::Static) continue;
    out.labels[v] = VertexLabel::MeshIntersecting;
    out.targets[v].reset();
  }
  return out;
}

void zero_mesh_intersecting_deltas(const MeshState& state, std::vector<Vec3>& delta) {
  if (delta.size() != state.labels.size())
    throw InvalidInput("zero_mesh_intersecting_deltas: " + std::to_string(delta.size()) + " deltas for " +
                       std::to_string(state.labels.size()) + " vertices");
  for (std::size_t v = 0; v < delta.size(); ++v)
    if (state.labels[v] == VertexLabel::MeshIntersecting) delta[v] = {0, 0, 0};
}

}  // namespace psm
