// Static vertex removal and boundary loops; see remove_static.h.
#include "stages/assemble/remove_static.h"

#include <algorithm>
#include <map>
#include <numeric>
#include <string>

#include "pipeline/errors.h"

namespace psm {
namespace {

using Edge = std::pair<std::int32_t, std::int32_t>;

//! Directed half-edge -> face index, over the alive faces.
std::map<Edge, std::size_t> half_edges(const std::vector<Triangle>& tris, const std::vector<std::uint8_t>& alive) {
  std::map<Edge, std::size_t> h;
  for (std::size_t f = 0; f < tris.size(); ++f) {
    if (!alive[f]) continue;
    for (int k = 0; k < 3; ++k) {
      const Edge e{tris[f][k], tris[f][(k + 1) % 3]};
      if (!h.emplace(e, f).second)
        throw TopologyError("remove_static: half-edge " + std::to_string(e.first) + "->" + std::to_string(e.second) +
                            " appears twice (inconsistent orientation or non-manifold edge)");
    }
  }
  return h;
}

//! One round of clean-up; returns the number of faces removed.
std::int64_t cleanup_round(const std::vector<Triangle>& tris, std::vector<std::uint8_t>& alive, std::size_t nv) {
  const auto h = half_edges(tris, alive);
  std::vector<int> boundary_out(nv, 0);
  std::vector<std::uint8_t> kill(tris.size(), 0);
  for (std::size_t f = 0; f < tris.size(); ++f) {
    if (!alive[f]) continue;
    int boundary = 0;
    for (int k = 0; k < 3; ++k) {
      const std::int32_t a = tris[f][k], b = tris[f][(k + 1) % 3];
      if (!h.count({b, a})) {
        ++boundary;
        ++boundary_out[static_cast<std::size_t>(a)];
      }
    }
    if (boundary >= 2) kill[f] = 1;  // an ear or an isolated face
  }
  for (std::size_t f = 0; f < tris.size(); ++f)
    if (alive[f])
      for (int k = 0; k < 3; ++k)
        if (boundary_out[static_cast<std::size_t>(tris[f][k])] > 1) kill[f] = 1;  // a vertex with two fans
  std::int64_t n = 0;
  for (std::size_t f = 0; f < tris.size(); ++f)
    if (kill[f] && alive[f]) alive[f] = 0, ++n;
  return n;
}

//! Keeps the largest edge-connected component of the alive faces; returns the number of faces removed.
std::int64_t keep_largest_component(const std::vector<Triangle>& tris, std::vector<std::uint8_t>& alive) {
  const auto h = half_edges(tris, alive);
  std::vector<int> comp(tris.size(), -1);
  std::vector<std::int64_t> sizes;
  for (std::size_t s = 0; s < tris.size(); ++s) {
    if (!alive[s] || comp[s] >= 0) continue;
    const int c = static_cast<int>(sizes.size());
    sizes.push_back(0);
    std::vector<std::size_t> stack{s};
    comp[s] = c;
    while (!stack.empty()) {
      const std::size_t f = stack.back();
      stack.pop_back();
      ++sizes[static_cast<std::size_t>(c)];
      for (int k = 0; k < 3; ++k) {
        const auto it = h.find({tris[f][(k + 1) % 3], tris[f][k]});
        if (it != h.end() && comp[it->second] < 0) comp[it->second] = c, stack.push_back(it->second);
      }
    }
  }
  if (sizes.size() <= 1) return 0;
  const int best = static_cast<int>(std::max_element(sizes.begin(), sizes.end()) - sizes.begin());
  std::int64_t n = 0;
  for (std::size_t f = 0; f < tris.size(); ++f)
    if (alive[f] && comp[f] != best) alive[f] = 0, ++n;
  return n;
}

}  // namespace

std::vector<std::vector<std::int32_t>> boundary_loops(const std::vector<Triangle>& triangles,
                                                      std::size_t vertex_count) {
  const std::vector<std::uint8_t> alive(triangles.size(), 1);
  const auto h = half_edges(triangles, alive);
  std::vector<std::int32_t> next(vertex_count, -1);
  for (const auto& [e, f] : h) {
    (void)f;
    if (h.count({e.second, e.first})) continue;
    if (next[static_cast<std::size_t>(e.first)] >= 0)
      throw TopologyError("boundary_loops: vertex " + std::to_string(e.first) +
                          " has two outgoing boundary half-edges (non-manifold boundary)");
    next[static_cast<std::size_t>(e.first)] = e.second;
  }
  std::vector<std::vector<std::int32_t>> loops;
  std::vector<std::uint8_t> seen(vertex_count, 0);
  for (std::size_t s = 0; s < vertex_count; ++s) {
    if (next[s] < 0 || seen[s]) continue;
    std::vector<std::int32_t> loop;
    std::int32_t v = static_cast<std::int32_t>(s);
    while (!seen[static_cast<std::size_t>(v)]) {
      seen[static_cast<std::size_t>(v)] = 1;
      loop.push_back(v);
      v = next[static_cast<std::size_t>(v)];
      if (v < 0) throw TopologyError("boundary_loops: open boundary chain at vertex " + std::to_string(loop.back()));
    }
    if (v != static_cast<std::int32_t>(s))
      throw TopologyError("boundary_loops: boundary chain from vertex " + std::to_string(s) + " does not close");
    loops.push_back(std::move(loop));
  }
  return loops;
}

StaticRemoval remove_static(const PartialMesh& mesh) {
  const std::size_t nv = mesh.vertices_lps_mm.size();
  if (mesh.is_static.size() != nv)
    throw InvalidInput("remove_static: " + std::to_string(mesh.is_static.size()) + " static flags for " +
                       std::to_string(nv) + " vertices");
  for (const Triangle& t : mesh.triangles)
    for (std::int32_t v : t)
      if (v < 0 || static_cast<std::size_t>(v) >= nv)
        throw InvalidInput("remove_static: vertex index " + std::to_string(v) + " out of range");
  StaticRemoval r;
  std::vector<std::uint8_t> alive(mesh.triangles.size(), 1);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (std::int32_t v : mesh.triangles[f])
      if (mesh.is_static[static_cast<std::size_t>(v)]) alive[f] = 0;
  r.static_vertices = std::count_if(mesh.is_static.begin(), mesh.is_static.end(), [](auto s) { return s != 0; });
  if (r.static_vertices > 0) {
    for (;;) {
      std::int64_t n = cleanup_round(mesh.triangles, alive, nv);
      n += keep_largest_component(mesh.triangles, alive);
      r.cleanup_faces += n;
      if (n == 0) break;
    }
  }
  std::vector<std::uint8_t> used(nv, 0);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    if (alive[f]) {
      r.triangles.push_back(mesh.triangles[f]);
      for (std::int32_t v : mesh.triangles[f]) used[static_cast<std::size_t>(v)] = 1;
    }
  r.removed_faces = static_cast<std::int64_t>(mesh.triangles.size() - r.triangles.size());
  r.removed_vertices = std::count(used.begin(), used.end(), std::uint8_t{0});
  r.loops = boundary_loops(r.triangles, nv);
  return r;
}

}  // namespace psm
