#include "stages/tetrahedralize/capped_slivers.h"

#include <algorithm>
#include <limits>
#include <map>
#include <set>

namespace psm {
namespace {

using Face = std::array<std::int32_t, 3>;

Face sorted(Face f) {
  std::sort(f.begin(), f.end());
  return f;
}

}  // namespace

std::vector<std::array<Vec3, 2>> capped_sliver_edges(const TetMesh& mesh, const std::vector<TetBoundaryFace>& boundary,
                                                     double min_dihedral_deg) {
  std::set<Face> on_surface;
  std::set<std::pair<std::int32_t, std::int32_t>> surface_edges;
  for (const TetBoundaryFace& f : boundary) {
    on_surface.insert(sorted(f.vertices));
    for (int k = 0; k < 3; ++k)
      surface_edges.insert(
          std::minmax(f.vertices[static_cast<std::size_t>(k)], f.vertices[static_cast<std::size_t>((k + 1) % 3)]));
  }
  const std::vector<TetElementQuality> quality = tet_mesh_quality(mesh);
  std::set<std::array<Vec3, 2>> edges;
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    if (!(quality[t].min_dihedral_deg < min_dihedral_deg)) continue;
    const auto& T = mesh.tets[t];
    std::vector<int> surface_faces;  // index of the corner opposite each face on the surface
    for (int k = 0; k < 4; ++k) {
      Face f{};
      for (int l = 0, j = 0; l < 4; ++l)
        if (l != k) f[static_cast<std::size_t>(j++)] = T[static_cast<std::size_t>(l)];
      if (on_surface.count(sorted(f))) surface_faces.push_back(k);
    }
    const auto add = [&](std::int32_t a, std::int32_t b) {
      std::array<Vec3, 2> e{mesh.vertices_lps_mm[static_cast<std::size_t>(a)],
                            mesh.vertices_lps_mm[static_cast<std::size_t>(b)]};
      if (e[1] < e[0]) std::swap(e[0], e[1]);
      edges.insert(e);
    };
    if (surface_faces.size() == 2) {
      // The shared edge joins the two corners that are opposite neither face.
      std::array<std::int32_t, 2> e{};
      for (int l = 0, j = 0; l < 4; ++l)
        if (l != surface_faces[0] && l != surface_faces[1])
          e[static_cast<std::size_t>(j++)] = T[static_cast<std::size_t>(l)];
      add(e[0], e[1]);
      continue;
    }
    // Any other bad tet with its corners on the surface: the surface edges among its own edges.
    for (int a = 0; a < 4; ++a)
      for (int b = a + 1; b < 4; ++b) {
        const auto key = std::minmax(T[static_cast<std::size_t>(a)], T[static_cast<std::size_t>(b)]);
        if (surface_edges.count(key)) add(key.first, key.second);
      }
  }
  return {edges.begin(), edges.end()};
}

std::size_t split_surface_edges(std::vector<Vec3>& points, std::vector<std::array<std::int32_t, 3>>& triangles,
                                std::vector<int>& triangle_tags, const std::vector<std::array<Vec3, 2>>& edges) {
  std::map<Vec3, std::int32_t> index;
  for (std::size_t i = 0; i < points.size(); ++i) index.emplace(points[i], static_cast<std::int32_t>(i));
  std::map<std::pair<std::int32_t, std::int32_t>, std::vector<std::size_t>> users;  // edge -> triangles using it
  for (std::size_t t = 0; t < triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const std::int32_t a = triangles[t][static_cast<std::size_t>(k)],
                         b = triangles[t][static_cast<std::size_t>((k + 1) % 3)];
      users[std::minmax(a, b)].push_back(t);
    }
  std::set<std::size_t> touched;  // a triangle is split once per call (two of its edges would need a re-index)
  std::size_t split = 0;
  for (const auto& e : edges) {
    const auto ia = index.find(e[0]), ib = index.find(e[1]);
    if (ia == index.end() || ib == index.end()) continue;
    const auto it = users.find(std::minmax(ia->second, ib->second));
    if (it == users.end()) continue;
    if (std::any_of(it->second.begin(), it->second.end(), [&](std::size_t t) { return touched.count(t) > 0; }))
      continue;
    const auto m = static_cast<std::int32_t>(points.size());
    points.push_back(0.5 * (e[0] + e[1]));
    for (std::size_t t : it->second) {
      touched.insert(t);
      auto tri = triangles[t];
      int k = 0;  // the corner where the edge starts, in this triangle's orientation
      while (!((tri[static_cast<std::size_t>(k)] == ia->second || tri[static_cast<std::size_t>(k)] == ib->second) &&
               (tri[static_cast<std::size_t>((k + 1) % 3)] == ia->second ||
                tri[static_cast<std::size_t>((k + 1) % 3)] == ib->second)))
        ++k;
      const std::int32_t p = tri[static_cast<std::size_t>(k)], q = tri[static_cast<std::size_t>((k + 1) % 3)],
                         r = tri[static_cast<std::size_t>((k + 2) % 3)];
      triangles[t] = {p, m, r};
      triangles.push_back({m, q, r});
      triangle_tags.push_back(triangle_tags[t]);
    }
    ++split;
  }
  return split;
}

}  // namespace psm

namespace psm {
namespace {

//! Smallest dihedral angle over the tets of `star`; -1 when one is inverted or flat, or when one's radius-edge ratio
//! exceeds `max_radius_edge` (a move must not trade one quality measure for the other).
double star_min_dihedral(const TetMesh& m, const std::vector<std::size_t>& star,
                         double max_radius_edge = std::numeric_limits<double>::infinity()) {
  double worst = 180;
  for (std::size_t t : star) {
    const auto& T = m.tets[t];
    const auto& X = m.vertices_lps_mm;
    const Vec3 &a = X[static_cast<std::size_t>(T[0])], &b = X[static_cast<std::size_t>(T[1])],
               &c = X[static_cast<std::size_t>(T[2])], &d = X[static_cast<std::size_t>(T[3])];
    if (!(dot(cross(b - a, c - a), d - a) > 0)) return -1;  // inverted or flat: never accepted
    const TetElementQuality e = tet_element_quality(a, b, c, d);
    if (e.radius_edge_ratio > max_radius_edge) return -1;
    worst = std::min(worst, e.min_dihedral_deg);
  }
  return worst;
}

}  // namespace

SliverSmoothingResult smooth_sliver_vertices(TetMesh& mesh, const std::vector<TetBoundaryFace>& boundary,
                                             double min_dihedral_deg, double max_radius_edge_ratio, int passes) {
  SliverSmoothingResult res;
  const std::size_t nv = mesh.vertices_lps_mm.size();
  std::vector<char> fixed(nv, 0);
  for (const TetBoundaryFace& f : boundary)
    for (std::int32_t v : f.vertices) fixed[static_cast<std::size_t>(v)] = 1;
  std::vector<std::vector<std::size_t>> star(nv);
  for (std::size_t t = 0; t < mesh.tets.size(); ++t)
    for (std::int32_t v : mesh.tets[t]) star[static_cast<std::size_t>(v)].push_back(t);
  std::vector<TetElementQuality> q = tet_mesh_quality(mesh);
  res.min_dihedral_before_deg = 180;
  for (const auto& e : q) res.min_dihedral_before_deg = std::min(res.min_dihedral_before_deg, e.min_dihedral_deg);
  std::set<std::size_t> moved;
  for (int pass = 0; pass < passes; ++pass) {
    std::vector<std::size_t> bad;
    for (std::size_t t = 0; t < mesh.tets.size(); ++t)
      if (star_min_dihedral(mesh, {t}) < min_dihedral_deg) bad.push_back(t);
    if (bad.empty()) break;
    bool any = false;
    for (std::size_t t : bad)
      for (std::int32_t vi : mesh.tets[t]) {
        const auto v = static_cast<std::size_t>(vi);
        if (fixed[v]) continue;
        Vec3& p = mesh.vertices_lps_mm[v];
        double star_radius_edge = 0;  // the worse of the bound and the star's present worst
        for (std::size_t s : star[v]) star_radius_edge = std::max(star_radius_edge, q[s].radius_edge_ratio);
        const double radius_edge_limit = std::max(max_radius_edge_ratio, star_radius_edge);
        double best = star_min_dihedral(mesh, star[v]);
        double shortest = 1e300;
        Vec3 centroid{0, 0, 0};
        std::size_t count = 0;
        for (std::size_t s : star[v])
          for (std::int32_t w : mesh.tets[s])
            if (static_cast<std::size_t>(w) != v) {
              const Vec3& o = mesh.vertices_lps_mm[static_cast<std::size_t>(w)];
              shortest = std::min(shortest, norm(o - p));
              centroid = centroid + o;
              ++count;
            }
        const Vec3 start = p;
        const auto try_at = [&](const Vec3& cand) {
          const Vec3 keep = p;
          p = cand;
          const double m = star_min_dihedral(mesh, star[v], radius_edge_limit);
          if (m > best + 1e-9) {
            best = m;
            return true;
          }
          p = keep;
          return false;
        };
        if (count > 0) try_at((1.0 / static_cast<double>(count)) * centroid);
        for (double step = 0.5 * shortest; step > shortest / 17; step *= 0.5)
          for (int it = 0, improved = 1; improved && it < 20; ++it) {
            improved = 0;
            for (int a = 0; a < 3; ++a)
              for (double sgn : {-1.0, 1.0}) {
                Vec3 cand = p;
                cand[static_cast<std::size_t>(a)] += sgn * step;
                if (try_at(cand)) improved = 1;
              }
          }
        if (p != start) {
          moved.insert(v);
          any = true;
          for (std::size_t s : star[v]) {
            const auto& T = mesh.tets[s];
            const auto& X = mesh.vertices_lps_mm;
            q[s] = tet_element_quality(X[static_cast<std::size_t>(T[0])], X[static_cast<std::size_t>(T[1])],
                                       X[static_cast<std::size_t>(T[2])], X[static_cast<std::size_t>(T[3])]);
          }
        }
      }
    if (!any) break;
  }
  res.vertices_moved = moved.size();
  q = tet_mesh_quality(mesh);
  res.min_dihedral_after_deg = 180;
  for (const auto& e : q) res.min_dihedral_after_deg = std::min(res.min_dihedral_after_deg, e.min_dihedral_deg);
  return res;
}

}  // namespace psm
