// Combinatorial analysis of a triangle surface; see surface_topology.h.
#include "stages/validate/surface_topology.h"

#include <algorithm>
#include <numeric>
#include <tuple>

namespace psm {
namespace {

//! Union-find with path halving and union by size.
class DisjointSets {
 public:
  explicit DisjointSets(std::size_t n) : parent_(n), size_(n, 1) { std::iota(parent_.begin(), parent_.end(), 0); }
  std::int32_t find(std::int32_t x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  void unite(std::int32_t a, std::int32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (size_[a] < size_[b]) std::swap(a, b);
    parent_[b] = a;
    size_[a] += size_[b];
  }

 private:
  std::vector<std::int32_t> parent_, size_;
};

struct HalfEdge {
  std::int32_t lo, hi, face;
  std::int8_t k;  // edge (t[k], t[k+1]) of the face
  bool forward;   // t[k] == lo
};

void classify_faces(const SurfaceMesh& mesh, SurfaceTopology& topo) {
  const auto nv = static_cast<std::int64_t>(mesh.vertices_lps_mm.size());
  std::vector<bool> finite(mesh.vertices_lps_mm.size());
  for (std::size_t v = 0; v < finite.size(); ++v) {
    finite[v] = all_finite(mesh.vertices_lps_mm[v]);
    if (!finite[v]) ++topo.non_finite_vertices;
  }
  topo.face_status.assign(mesh.triangles.size(), FaceStatus::Ok);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    FaceStatus s = FaceStatus::Ok;
    for (int k = 0; k < 3; ++k)
      if (t[k] < 0 || t[k] >= nv) s = FaceStatus::BadIndex;
    if (s == FaceStatus::Ok && !(finite[t[0]] && finite[t[1]] && finite[t[2]])) s = FaceStatus::NonFinite;
    if (s == FaceStatus::Ok && (t[0] == t[1] || t[1] == t[2] || t[0] == t[2])) s = FaceStatus::RepeatedIndex;
    topo.face_status[f] = s;
    switch (s) {
      case FaceStatus::Ok:
        ++topo.usable_faces;
        break;
      case FaceStatus::BadIndex:
        ++topo.bad_index_faces;
        break;
      case FaceStatus::NonFinite:
        ++topo.non_finite_faces;
        break;
      case FaceStatus::RepeatedIndex:
        ++topo.repeated_index_faces;
        break;
    }
  }
}

void build_edges(const SurfaceMesh& mesh, SurfaceTopology& topo) {
  std::vector<HalfEdge> hes;
  hes.reserve(static_cast<std::size_t>(topo.usable_faces) * 3);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    if (topo.face_status[f] != FaceStatus::Ok) continue;
    const auto& t = mesh.triangles[f];
    for (int k = 0; k < 3; ++k) {
      const std::int32_t a = t[k], b = t[(k + 1) % 3];
      hes.push_back({std::min(a, b), std::max(a, b), static_cast<std::int32_t>(f), static_cast<std::int8_t>(k), a < b});
    }
  }
  std::sort(hes.begin(), hes.end(), [](const HalfEdge& x, const HalfEdge& y) {
    return std::tie(x.lo, x.hi, x.face, x.k) < std::tie(y.lo, y.hi, y.face, y.k);
  });
  topo.face_edges.assign(mesh.triangles.size(), {-1, -1, -1});
  topo.edge_faces.reserve(hes.size());
  for (std::size_t i = 0; i < hes.size();) {
    std::size_t j = i;
    TopoEdge e;
    e.v0 = hes[i].lo;
    e.v1 = hes[i].hi;
    e.face_begin = static_cast<std::int32_t>(topo.edge_faces.size());
    const auto id = static_cast<std::int32_t>(topo.edges.size());
    for (; j < hes.size() && hes[j].lo == e.v0 && hes[j].hi == e.v1; ++j) {
      topo.edge_faces.push_back(hes[j].face);
      topo.face_edges[hes[j].face][hes[j].k] = id;
      ++e.faces;
      if (hes[j].forward) ++e.forward;
    }
    topo.edges.push_back(e);
    if (e.faces == 1) ++topo.boundary_edges;
    if (e.faces > 2) ++topo.non_manifold_edges;
    if (e.faces == 2 && e.forward != 1) ++topo.inconsistent_orientation_edges;
    i = j;
  }
}

void count_boundary_loops(const SurfaceMesh& mesh, SurfaceTopology& topo) {
  if (topo.boundary_edges == 0) return;
  DisjointSets sets(mesh.vertices_lps_mm.size());
  std::vector<bool> on_boundary(mesh.vertices_lps_mm.size(), false);
  for (const TopoEdge& e : topo.edges)
    if (e.faces == 1) {
      sets.unite(e.v0, e.v1);
      on_boundary[e.v0] = on_boundary[e.v1] = true;
    }
  for (std::size_t v = 0; v < on_boundary.size(); ++v)
    if (on_boundary[v] && sets.find(static_cast<std::int32_t>(v)) == static_cast<std::int32_t>(v))
      ++topo.boundary_loops;
}

void count_duplicates(const SurfaceMesh& mesh, SurfaceTopology& topo) {
  std::vector<std::array<std::int32_t, 3>> keys;
  keys.reserve(static_cast<std::size_t>(topo.usable_faces));
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    if (topo.face_status[f] != FaceStatus::Ok) continue;
    auto t = mesh.triangles[f];
    std::sort(t.begin(), t.end());
    keys.push_back(t);
  }
  std::sort(keys.begin(), keys.end());
  topo.duplicate_faces = static_cast<std::int64_t>(
      keys.size() - static_cast<std::size_t>(std::distance(keys.begin(), std::unique(keys.begin(), keys.end()))));
}

void label_components(const SurfaceMesh& mesh, SurfaceTopology& topo) {
  const std::size_t nf = mesh.triangles.size();
  DisjointSets sets(nf);
  for (const TopoEdge& e : topo.edges)
    for (std::int32_t i = 1; i < e.faces; ++i)
      sets.unite(topo.edge_faces[e.face_begin], topo.edge_faces[e.face_begin + i]);
  // Roots -> provisional labels in face order, then relabel largest first (stable on first face).
  std::vector<std::int32_t> root_label(nf, -1), provisional(nf, -1);
  std::vector<std::int64_t> count;
  for (std::size_t f = 0; f < nf; ++f) {
    if (topo.face_status[f] != FaceStatus::Ok) continue;
    const std::int32_t r = sets.find(static_cast<std::int32_t>(f));
    if (root_label[r] < 0) {
      root_label[r] = static_cast<std::int32_t>(count.size());
      count.push_back(0);
    }
    provisional[f] = root_label[r];
    ++count[root_label[r]];
  }
  std::vector<std::int32_t> order(count.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::int32_t a, std::int32_t b) { return count[a] > count[b]; });
  std::vector<std::int32_t> relabel(count.size());
  for (std::size_t i = 0; i < order.size(); ++i) relabel[order[i]] = static_cast<std::int32_t>(i);
  topo.face_component.assign(nf, -1);
  topo.components.assign(count.size(), TopoComponent{});
  for (std::size_t f = 0; f < nf; ++f)
    if (provisional[f] >= 0) {
      topo.face_component[f] = relabel[provisional[f]];
      ++topo.components[topo.face_component[f]].faces;
    }
  for (const TopoEdge& e : topo.edges) {
    TopoComponent& c = topo.components[topo.face_component[topo.edge_faces[e.face_begin]]];
    ++c.edges;
    if (e.faces == 1) ++c.boundary_edges;
    if (e.faces > 2) ++c.non_manifold_edges;
    if (e.faces == 2 && e.forward != 1) ++c.inconsistent_orientation_edges;
  }
}

//! Vertex fans: per vertex, its faces joined through the edges at the vertex. Counts unreferenced vertices, the
//! vertices per component and the non-manifold vertices (globally and per component).
void analyze_vertices(const SurfaceMesh& mesh, SurfaceTopology& topo) {
  const std::size_t nv = mesh.vertices_lps_mm.size();
  std::vector<std::int32_t> offset(nv + 1, 0);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    if (topo.face_status[f] == FaceStatus::Ok)
      for (int k = 0; k < 3; ++k) ++offset[mesh.triangles[f][k] + 1];
  std::partial_sum(offset.begin(), offset.end(), offset.begin());
  std::vector<std::int32_t> vf(static_cast<std::size_t>(offset[nv])), fill(offset.begin(), offset.end() - 1);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    if (topo.face_status[f] == FaceStatus::Ok)
      for (int k = 0; k < 3; ++k) vf[fill[mesh.triangles[f][k]]++] = static_cast<std::int32_t>(f);

  std::vector<std::pair<std::int32_t, std::int32_t>> spokes;  // (other vertex, local face index)
  std::vector<std::int32_t> parent, fan_component;
  for (std::size_t v = 0; v < nv; ++v) {
    const std::int32_t b = offset[v], n = offset[v + 1] - b;
    if (n == 0) {
      ++topo.unreferenced_vertices;
      continue;
    }
    spokes.clear();
    parent.resize(static_cast<std::size_t>(n));
    std::iota(parent.begin(), parent.end(), 0);
    for (std::int32_t i = 0; i < n; ++i) {
      const auto& t = mesh.triangles[vf[b + i]];
      for (int k = 0; k < 3; ++k)
        if (t[k] != static_cast<std::int32_t>(v)) spokes.emplace_back(t[k], i);
    }
    std::sort(spokes.begin(), spokes.end());
    auto find = [&](std::int32_t x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    for (std::size_t s = 1; s < spokes.size(); ++s)
      if (spokes[s].first == spokes[s - 1].first) parent[find(spokes[s].second)] = find(spokes[s - 1].second);
    // Component of each fan; a component with two fans at v makes v non-manifold inside that component.
    fan_component.clear();
    std::int32_t fans = 0;
    for (std::int32_t i = 0; i < n; ++i)
      if (find(i) == i) {
        ++fans;
        fan_component.push_back(topo.face_component[vf[b + i]]);
      }
    if (fans > 1) ++topo.non_manifold_vertices;
    std::sort(fan_component.begin(), fan_component.end());
    for (std::size_t i = 0; i < fan_component.size(); ++i) {
      if (i > 0 && fan_component[i] == fan_component[i - 1]) {
        if (i == 1 || fan_component[i - 2] != fan_component[i])
          ++topo.components[fan_component[i]].non_manifold_vertices;
        continue;
      }
      ++topo.components[fan_component[i]].vertices;
    }
  }
}

}  // namespace

int TopoComponent::genus() const {
  if (!closed() || !manifold() || !oriented()) return -1;
  const std::int64_t chi = euler_characteristic();
  if (chi > 2 || (2 - chi) % 2 != 0) return -1;
  return static_cast<int>((2 - chi) / 2);
}

SurfaceTopology analyze_topology(const SurfaceMesh& mesh) {
  SurfaceTopology topo;
  classify_faces(mesh, topo);
  build_edges(mesh, topo);
  count_boundary_loops(mesh, topo);
  count_duplicates(mesh, topo);
  label_components(mesh, topo);
  analyze_vertices(mesh, topo);
  return topo;
}

}  // namespace psm
