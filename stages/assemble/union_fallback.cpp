// The corefinement union fallback; see union_fallback.h.
#include "stages/assemble/union_fallback.h"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/corefinement.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Surface_mesh.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "pipeline/errors.h"
#include "stages/assemble/mesh_checks.h"

namespace psm {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using CMesh = CGAL::Surface_mesh<K::Point_3>;
using Primitive = CGAL::AABB_face_graph_triangle_primitive<CMesh>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;

CMesh to_cgal(const std::vector<Vec3>& pos, const std::vector<Triangle>& tris) {
  CMesh m;
  for (const Vec3& p : pos) m.add_vertex(K::Point_3(p[0], p[1], p[2]));
  for (const Triangle& t : tris)
    if (m.add_face(CMesh::Vertex_index(static_cast<std::uint32_t>(t[0])), CMesh::Vertex_index(static_cast<std::uint32_t>(t[1])),
                   CMesh::Vertex_index(static_cast<std::uint32_t>(t[2]))) == CMesh::null_face())
      throw TopologyError("union_fallback: a partial mesh is not a manifold surface");
  return m;
}

SurfaceMesh from_cgal(const CMesh& m) {
  SurfaceMesh s;
  std::vector<std::int32_t> index(m.number_of_vertices() + m.number_of_removed_vertices(), -1);
  for (auto v : m.vertices()) {
    index[v.idx()] = static_cast<std::int32_t>(s.vertices_lps_mm.size());
    const auto& p = m.point(v);
    s.vertices_lps_mm.push_back({p.x(), p.y(), p.z()});
  }
  for (auto f : m.faces()) {
    Triangle t{};
    int k = 0;
    for (auto v : CGAL::vertices_around_face(m.halfedge(f), m)) {
      if (k < 3) t[static_cast<std::size_t>(k)] = index[v.idx()];
      ++k;
    }
    if (k != 3) throw TopologyError("union_fallback: CGAL returned a face of " + std::to_string(k) + " vertices");
    s.triangles.push_back(t);
  }
  return s;
}

//! Median edge length (mm) over all the partial meshes' faces (1 mm without faces).
double median_edge_mm(const std::vector<PartialMesh>& meshes) {
  std::vector<double> e;
  for (const PartialMesh& m : meshes) {
    const std::vector<double> l = face_edge_lengths_mm(m.vertices_lps_mm, m.triangles);
    e.insert(e.end(), l.begin(), l.end());
  }
  return median_or(std::move(e), 1.0);
}

//! The component of largest signed volume; the others (cavities left where 3+ meshes meet, negative volume, or
//! stray pieces) are dropped and counted.
SurfaceMesh keep_outer_component(const SurfaceMesh& s, std::int64_t& dropped) {
  const std::size_t nv = s.vertices_lps_mm.size();
  std::vector<std::int32_t> parent(nv);
  for (std::size_t v = 0; v < nv; ++v) parent[v] = static_cast<std::int32_t>(v);
  auto find = [&](std::int32_t x) {
    while (parent[static_cast<std::size_t>(x)] != x) x = parent[static_cast<std::size_t>(x)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(x)])];
    return x;
  };
  for (const Triangle& t : s.triangles)
    for (int k = 0; k < 3; ++k) parent[static_cast<std::size_t>(find(t[k]))] = find(t[(k + 1) % 3]);
  std::map<std::int32_t, double> volume;
  for (const Triangle& t : s.triangles)
    volume[find(t[0])] += dot(s.vertices_lps_mm[static_cast<std::size_t>(t[0])],
                              cross(s.vertices_lps_mm[static_cast<std::size_t>(t[1])], s.vertices_lps_mm[static_cast<std::size_t>(t[2])])) / 6;
  dropped = static_cast<std::int64_t>(volume.size()) - 1;
  if (volume.size() <= 1) return s;
  std::int32_t best = volume.begin()->first;
  for (const auto& [root, v] : volume)
    if (v > volume[best]) best = root;
  std::vector<std::int32_t> index(nv, -1);
  SurfaceMesh out;
  for (const Triangle& t : s.triangles) {
    if (find(t[0]) != best) continue;
    Triangle u{};
    for (int k = 0; k < 3; ++k) {
      auto& i = index[static_cast<std::size_t>(t[k])];
      if (i < 0) i = static_cast<std::int32_t>(out.vertices_lps_mm.size()), out.vertices_lps_mm.push_back(s.vertices_lps_mm[static_cast<std::size_t>(t[k])]);
      u[k] = i;
    }
    out.triangles.push_back(u);
  }
  return out;
}

}  // namespace

UnionFallbackResult union_fallback(const std::vector<PartialMesh>& meshes, const UnionFallbackOptions& options) {
  if (meshes.empty()) throw InvalidInput("union_fallback: no meshes");
  if (!(options.margin_mm >= 0) || options.remesh_rings < 0)
    throw InvalidInput("union_fallback: margin_mm " + std::to_string(options.margin_mm) + ", remesh_rings " +
                       std::to_string(options.remesh_rings));
  UnionFallbackResult r;
  std::vector<CMesh> dilated;
  std::set<std::array<double, 3>> input_points;
  for (std::size_t i = 0; i < meshes.size(); ++i) {
    const PartialMesh& m = meshes[i];
    if (m.is_static.size() != m.vertices_lps_mm.size()) throw InvalidInput("union_fallback: static flag count");
    std::vector<Vec3> pos = m.vertices_lps_mm;
    if (meshes.size() > 1 && std::any_of(m.is_static.begin(), m.is_static.end(), [](auto s) { return s != 0; })) {
      CMesh others;
      for (std::size_t j = 0; j < meshes.size(); ++j)
        if (j != i) {
          const CMesh o = to_cgal(meshes[j].vertices_lps_mm, meshes[j].triangles);
          others += o;
        }
      Tree tree(faces(others).first, faces(others).second, others);
      tree.accelerate_distance_queries();
      // Each static vertex moves through its closest point on the other meshes and on by the margin; the field is
      // then averaged twice over static neighbours so the contact patch moves smoothly (no spikes at the rim).
      const std::vector<Vec3> n = area_weighted_normals(m.vertices_lps_mm, m.triangles);
      std::vector<Vec3> move(pos.size(), Vec3{0, 0, 0});
      for (std::size_t v = 0; v < pos.size(); ++v) {
        if (!m.is_static[v]) continue;
        const Vec3& p = pos[v];
        const K::Point_3 c = tree.closest_point(K::Point_3(p[0], p[1], p[2]));
        const Vec3 to{c.x() - p[0], c.y() - p[1], c.z() - p[2]};
        const double gap = norm(to);
        const Vec3 dir = gap > 1e-9 && dot(to, n[v]) > 0 ? (1.0 / gap) * to : n[v];
        move[v] = (gap + options.margin_mm) * dir;
      }
      std::vector<std::vector<std::int32_t>> nb(pos.size());
      for (const Triangle& t : m.triangles)
        for (int k = 0; k < 3; ++k) nb[static_cast<std::size_t>(t[k])].push_back(t[(k + 1) % 3]);
      for (int round = 0; round < 2; ++round) {
        std::vector<Vec3> next = move;
        for (std::size_t v = 0; v < pos.size(); ++v) {
          if (!m.is_static[v]) continue;
          Vec3 sum = move[v];
          double count = 1;
          for (std::int32_t w : nb[v])
            if (m.is_static[static_cast<std::size_t>(w)]) sum = sum + move[static_cast<std::size_t>(w)], count += 1;
          next[v] = (1.0 / count) * sum;
        }
        move = std::move(next);
      }
      bool ok = false;
      for (int attempt = 0; attempt < 4 && !ok; ++attempt) {
        const double scale = std::pow(0.5, attempt);
        std::vector<Vec3> trial = m.vertices_lps_mm;
        for (std::size_t v = 0; v < pos.size(); ++v) trial[v] = trial[v] + scale * move[v];
        if (!self_intersects(trial, m.triangles)) {
          pos = std::move(trial);
          ok = true;
          for (std::size_t v = 0; v < pos.size(); ++v)
            if (m.is_static[v]) ++r.dilated_vertices, r.max_dilation_mm = std::max(r.max_dilation_mm, scale * norm(move[v]));
        }
      }
      if (!ok) throw TopologyError("union_fallback: mesh " + std::to_string(i) + " self-intersects once dilated");
    }
    for (const Vec3& p : pos) input_points.insert(p);
    dilated.push_back(to_cgal(pos, m.triangles));
  }
  CMesh acc = dilated[0];
  for (std::size_t i = 1; i < dilated.size(); ++i) {
    CMesh out;
    bool ok = false;
    try {
      ok = PMP::corefine_and_compute_union(acc, dilated[i], out);
    } catch (const std::exception& e) {
      throw TopologyError(std::string("union_fallback: CGAL corefinement failed: ") + e.what());
    }
    if (!ok) throw TopologyError("union_fallback: the union with mesh " + std::to_string(i) + " is not manifold");
    acc = std::move(out);
  }
  acc.collect_garbage();
  SurfaceMesh plain = keep_outer_component(from_cgal(acc), r.cavities_removed);
  acc = to_cgal(plain.vertices_lps_mm, plain.triangles);
  for (std::size_t v = 0; v < plain.vertices_lps_mm.size(); ++v)
    if (!input_points.count(plain.vertices_lps_mm[v])) r.curve_vertex_indices.push_back(static_cast<std::int32_t>(v));
  r.curve_vertices = static_cast<std::int64_t>(r.curve_vertex_indices.size());
  r.surface = plain;
  if (options.remesh_rings > 0 && !r.curve_vertex_indices.empty()) {
    std::vector<std::uint8_t> near(acc.number_of_vertices(), 0);
    for (std::int32_t v : r.curve_vertex_indices) near[static_cast<std::size_t>(v)] = 1;
    for (int ring = 0; ring < options.remesh_rings; ++ring) {
      std::vector<std::uint8_t> grown = near;
      for (const Triangle& t : plain.triangles)
        if (near[static_cast<std::size_t>(t[0])] || near[static_cast<std::size_t>(t[1])] || near[static_cast<std::size_t>(t[2])])
          for (std::int32_t v : t) grown[static_cast<std::size_t>(v)] = 1;
      near = std::move(grown);
    }
    std::vector<CMesh::Face_index> patch;
    for (auto f : acc.faces()) {
      bool in = false;
      for (auto v : CGAL::vertices_around_face(acc.halfedge(f), acc)) in = in || near[v.idx()];
      if (in) patch.push_back(f);
    }
    CMesh remeshed = acc;
    try {
      std::vector<CMesh::Face_index> patch_copy;
      for (auto f : patch) patch_copy.push_back(CMesh::Face_index(f.idx()));
      PMP::isotropic_remeshing(patch_copy, median_edge_mm(meshes), remeshed,
                               CGAL::parameters::number_of_iterations(3));
      remeshed.collect_garbage();
      SurfaceMesh candidate = from_cgal(remeshed);
      if (check_surface(candidate).ok()) {
        r.surface = std::move(candidate);
        r.remeshed = true;
        r.curve_vertex_indices.clear();  // now: every vertex not at an input position (the remeshed band's own)
        for (std::size_t v = 0; v < r.surface.vertices_lps_mm.size(); ++v)
          if (!input_points.count(r.surface.vertices_lps_mm[v]))
            r.curve_vertex_indices.push_back(static_cast<std::int32_t>(v));
      } else {
        r.note = "isotropic remeshing of the seam band gave an invalid surface; kept the corefined union";
      }
    } catch (const std::exception& e) {
      r.note = std::string("isotropic remeshing failed (") + e.what() + "); kept the corefined union";
    }
  }
  r.surface.organ.clear();
  return r;
}

}  // namespace psm
