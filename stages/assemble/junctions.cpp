// Arcs of boundary loops at junctions, their pairing and the hole filler; see junctions.h.
#include "stages/assemble/junctions.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "pipeline/errors.h"

namespace psm {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

//! Runs of equal labels around a cycle: (start, length), starts ascending from a run boundary. One run covering the
//! whole cycle when all labels are equal.
std::vector<std::pair<std::size_t, std::size_t>> cyclic_runs(const std::vector<std::int32_t>& label) {
  const std::size_t n = label.size();
  std::size_t first = n;
  for (std::size_t i = 0; i < n; ++i)
    if (label[i] != label[(i + n - 1) % n]) {
      first = i;
      break;
    }
  if (first == n) return {{0, n}};
  std::vector<std::pair<std::size_t, std::size_t>> runs;
  for (std::size_t k = 0; k < n;) {
    const std::size_t s = (first + k) % n;
    std::size_t len = 1;
    while (k + len < n && label[(s + len) % n] == label[s]) ++len;
    runs.emplace_back(s, len);
    k += len;
  }
  return runs;
}

}  // namespace

std::vector<LoopArc> split_loops_by_facing(const std::vector<Vec3>& positions, const std::vector<BoundaryLoop>& loops,
                                           int min_arc_vertices) {
  if (min_arc_vertices < 1)
    throw InvalidInput("split_loops_by_facing: min_arc_vertices = " + std::to_string(min_arc_vertices) + " < 1");
  for (const BoundaryLoop& l : loops)
    for (std::int32_t v : l.vertices)
      if (v < 0 || static_cast<std::size_t>(v) >= positions.size())
        throw InvalidInput("split_loops_by_facing: vertex index " + std::to_string(v) + " out of range");
  std::vector<LoopArc> arcs;
  for (std::size_t l = 0; l < loops.size(); ++l) {
    const auto& L = loops[l].vertices;
    if (L.empty()) continue;
    std::vector<std::int32_t> label(L.size(), -1);
    for (std::size_t i = 0; i < L.size(); ++i) {
      double best = kInf;
      for (const BoundaryLoop& m : loops) {
        if (m.mesh == loops[l].mesh) continue;
        for (std::int32_t w : m.vertices) {
          const double d = norm(positions[static_cast<std::size_t>(L[i])] - positions[static_cast<std::size_t>(w)]);
          if (d < best) best = d, label[i] = m.mesh;
        }
      }
    }
    // Short runs take the label of the longer neighbouring run, the shortest first, until none is left.
    for (auto runs = cyclic_runs(label); runs.size() > 1; runs = cyclic_runs(label)) {
      std::size_t shortest = 0;
      for (std::size_t r = 1; r < runs.size(); ++r)
        if (runs[r].second < runs[shortest].second) shortest = r;
      if (runs[shortest].second >= static_cast<std::size_t>(min_arc_vertices)) break;
      const auto& prev = runs[(shortest + runs.size() - 1) % runs.size()];
      const auto& next = runs[(shortest + 1) % runs.size()];
      const std::int32_t to = label[(prev.second >= next.second ? prev : next).first];
      for (std::size_t k = 0; k < runs[shortest].second; ++k) label[(runs[shortest].first + k) % L.size()] = to;
    }
    const auto runs = cyclic_runs(label);
    for (const auto& [start, length] : runs) {
      LoopArc a{static_cast<std::int32_t>(l), loops[l].mesh, label[start], {}, runs.size() == 1};
      for (std::size_t k = 0; k < length; ++k) a.vertices.push_back(L[(start + k) % L.size()]);
      arcs.push_back(std::move(a));
    }
  }
  return arcs;
}

ArcPairing pair_arcs(const std::vector<Vec3>& positions, const std::vector<LoopArc>& arcs,
                     const AssembleOptions& options) {
  const std::size_t n = arcs.size();
  // mean[x][y]: mean distance from x's vertices to y's nearest; hits[x][y]: x's vertices whose nearest vertex of the
  // faced mesh lies on y.
  std::vector<std::vector<double>> mean(n, std::vector<double>(n, kInf));
  std::vector<std::vector<std::int32_t>> hits(n, std::vector<std::int32_t>(n, 0));
  for (std::size_t x = 0; x < n; ++x) {
    std::vector<double> sum(n, 0.0);
    for (std::int32_t v : arcs[x].vertices) {
      double best = kInf;
      std::size_t owner = n;
      for (std::size_t y = 0; y < n; ++y) {
        if (arcs[y].mesh != arcs[x].facing_mesh) continue;
        double d = kInf;
        for (std::int32_t w : arcs[y].vertices)
          d = std::min(d, norm(positions[static_cast<std::size_t>(v)] - positions[static_cast<std::size_t>(w)]));
        sum[y] += d;
        if (d < best) best = d, owner = y;
      }
      if (owner < n) ++hits[x][owner];
    }
    for (std::size_t y = 0; y < n; ++y)
      if (arcs[y].mesh == arcs[x].facing_mesh) mean[x][y] = sum[y] / static_cast<double>(arcs[x].vertices.size());
  }
  std::vector<std::int32_t> best(n, -1);
  for (std::size_t x = 0; x < n; ++x)
    for (std::size_t y = 0; y < n; ++y)
      if (hits[x][y] > 0 && (best[x] < 0 || hits[x][y] > hits[x][static_cast<std::size_t>(best[x])]))
        best[x] = static_cast<std::int32_t>(y);
  ArcPairing r;
  std::vector<std::uint8_t> paired(n, 0);
  std::vector<std::string> why(n);
  for (std::size_t x = 0; x < n; ++x) {
    const std::int32_t y = best[x];
    if (y < 0) {
      why[x] = "no arc of mesh " + std::to_string(arcs[x].facing_mesh);
      continue;
    }
    const auto yy = static_cast<std::size_t>(y);
    if (best[yy] != static_cast<std::int32_t>(x)) {
      why[x] = "best match arc " + std::to_string(y) + " is not mutual";
    } else if (arcs[yy].facing_mesh != arcs[x].mesh) {
      why[x] = "best match arc " + std::to_string(y) + " faces mesh " + std::to_string(arcs[yy].facing_mesh);
    } else if (arcs[x].closed != arcs[yy].closed) {
      why[x] = "a whole loop against a part of one (arc " + std::to_string(y) + ")";
    } else if (mean[x][yy] > options.max_pair_distance_mm || mean[yy][x] > options.max_pair_distance_mm) {
      why[x] = "arc " + std::to_string(y) + " is " + std::to_string(std::max(mean[x][yy], mean[yy][x])) +
               " mm away on average, more than max_pair_distance_mm";
    } else if (x < yy) {
      r.pairs.emplace_back(static_cast<std::int32_t>(x), y);
      paired[x] = paired[yy] = 1;
    }
  }
  for (std::size_t x = 0; x < n; ++x)
    if (!paired[x]) {
      r.unpaired.push_back(static_cast<std::int32_t>(x));
      r.problems.push_back("arc " + std::to_string(x) + " (" + std::to_string(arcs[x].vertices.size()) +
                           " vertices of loop " + std::to_string(arcs[x].loop) + ", mesh " +
                           std::to_string(arcs[x].mesh) + ", facing mesh " + std::to_string(arcs[x].facing_mesh) +
                           "): " + (why[x].empty() ? "its partner is unpaired" : why[x]));
    }
  return r;
}

std::vector<Triangle> fill_hole(const std::vector<Vec3>& positions, const std::vector<std::int32_t>& loop) {
  const std::size_t n = loop.size();
  if (n < 3) throw InvalidInput("fill_hole: a hole of " + std::to_string(n) + " vertices (need >= 3)");
  const std::vector<std::int32_t> u(loop.rbegin(), loop.rend());  // u[i] -> u[i + 1] are the reversed edges
  auto P = [&](std::size_t i) { return positions.at(static_cast<std::size_t>(u[i])); };
  auto area = [&](std::size_t i, std::size_t k, std::size_t j) { return 0.5 * norm(cross(P(k) - P(i), P(j) - P(i))); };
  // w[i][j]: least area of the polygon u[i], u[i + 1], ..., u[j]; split[i][j]: its apex k.
  std::vector<double> w(n * n, 0.0);
  std::vector<std::size_t> split(n * n, 0);
  for (std::size_t len = 2; len < n; ++len)
    for (std::size_t i = 0; i + len < n; ++i) {
      const std::size_t j = i + len;
      double best = kInf;
      for (std::size_t k = i + 1; k < j; ++k) {
        const double c = w[i * n + k] + w[k * n + j] + area(i, k, j);
        if (c < best) best = c, split[i * n + j] = k;
      }
      w[i * n + j] = best;
    }
  std::vector<Triangle> fill;
  std::vector<std::pair<std::size_t, std::size_t>> todo{{0, n - 1}};
  while (!todo.empty()) {
    const auto [i, j] = todo.back();
    todo.pop_back();
    if (j < i + 2) continue;
    const std::size_t k = split[i * n + j];
    fill.push_back({u[i], u[k], u[j]});
    todo.emplace_back(i, k);
    todo.emplace_back(k, j);
  }
  return fill;
}

}  // namespace psm
