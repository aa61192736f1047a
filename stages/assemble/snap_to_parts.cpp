// Pulling the mask surface back onto the partial meshes; see snap_to_parts.h.
#include "stages/assemble/snap_to_parts.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <numbers>
#include <optional>
#include <string>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"
#include "stages/assemble/mesh_checks.h"
#include "stages/segment/intersection_guard.h"

namespace psm {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Tri = K::Triangle_3;
using Primitive = CGAL::AABB_triangle_primitive<K, std::vector<Tri>::const_iterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;

constexpr std::size_t kBlock = 1024;  // vertices per work item (fixed, so results do not depend on the threads)

//! The partial meshes' free faces (no static vertex, not degenerate) and their unit normals.
struct Target {
  std::vector<Tri> faces;
  std::vector<Vec3> normals;
  Tree tree;
};

//! Runs fn(v) for every v in [0, n) over fixed blocks on `threads` workers.
template <class Fn>
void for_each_vertex(std::size_t n, int threads, const Fn& fn) {
  const std::size_t blocks = (n + kBlock - 1) / kBlock;
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  run_workers(resolve_threads(threads, static_cast<std::int64_t>(blocks)), stop, [&](int) {
    for (std::size_t b = next++; b < blocks && !stop; b = next++)
      for (std::size_t v = b * kBlock; v < std::min(n, (b + 1) * kBlock); ++v) fn(v);
  });
}

//! Smallest angle (degrees) of the triangle a, b, c; 0 when an edge has zero length.
double smallest_angle_deg(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double la = norm(b - c), lb = norm(c - a), lc = norm(a - b);
  if (!(la > 0.0 && lb > 0.0 && lc > 0.0)) return 0.0;
  auto angle = [](double opposite, double s1, double s2) {
    return std::acos(std::clamp((s1 * s1 + s2 * s2 - opposite * opposite) / (2.0 * s1 * s2), -1.0, 1.0));
  };
  return std::min({angle(la, lb, lc), angle(lb, lc, la), angle(lc, la, lb)}) * 180.0 / std::numbers::pi;
}

//! Sets back to `before` every vertex of each triangle that has a moved vertex and whose smallest angle in `after`
//! is below both `bound` and its smallest angle in `before`; repeats until none is left. Returns the set-backs.
std::int64_t revert_thin_triangles(const std::vector<Triangle>& tris, const std::vector<Vec3>& before,
                                   std::vector<Vec3>& after, double bound) {
  std::int64_t reverted = 0;
  for (bool again = true; again;) {
    again = false;
    for (const Triangle& t : tris) {
      const auto a = static_cast<std::size_t>(t[0]), b = static_cast<std::size_t>(t[1]),
                 c = static_cast<std::size_t>(t[2]);
      if (after[a] == before[a] && after[b] == before[b] && after[c] == before[c]) continue;
      const double now = smallest_angle_deg(after[a], after[b], after[c]);
      if (now >= bound || now >= smallest_angle_deg(before[a], before[b], before[c])) continue;
      for (std::size_t v : {a, b, c})
        if (after[v] != before[v]) after[v] = before[v], ++reverted, again = true;
    }
  }
  return reverted;
}

//! Unit normal of triangle a, b, c (zero when degenerate).
Vec3 unit_normal(const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 n = cross(b - a, c - a);
  const double len = norm(n);
  return len > 0.0 ? (1.0 / len) * n : Vec3{0, 0, 0};
}

//! The two triangles of every interior edge (closed manifold surface: each edge has two).
std::vector<std::array<std::int32_t, 2>> edge_face_pairs(const std::vector<Triangle>& tris) {
  std::vector<std::array<std::int64_t, 2>> half;  // (key of the undirected edge, face)
  const std::int64_t big = 1ll << 31;
  for (std::size_t f = 0; f < tris.size(); ++f)
    for (int k = 0; k < 3; ++k) {
      const std::int64_t a = tris[f][k], b = tris[f][(k + 1) % 3];
      half.push_back({std::min(a, b) * big + std::max(a, b), static_cast<std::int64_t>(f)});
    }
  std::sort(half.begin(), half.end());
  std::vector<std::array<std::int32_t, 2>> pairs;
  for (std::size_t i = 0; i + 1 < half.size(); ++i)
    if (half[i][0] == half[i + 1][0])
      pairs.push_back({static_cast<std::int32_t>(half[i][1]), static_cast<std::int32_t>(half[i + 1][1])}), ++i;
  return pairs;
}

//! Sets back to `before` the moved vertices of both faces of each edge whose fold (angle between the two face
//! normals) in `after` exceeds both `bound_deg` and its fold in `before`; repeats until none is left.
std::int64_t revert_sharp_folds(const std::vector<Triangle>& tris,
                                const std::vector<std::array<std::int32_t, 2>>& edges, const std::vector<Vec3>& before,
                                std::vector<Vec3>& after, double bound_deg) {
  const double bound_cos = std::cos(bound_deg * std::numbers::pi / 180.0);
  auto fold_cos = [&](const std::vector<Vec3>& x, const std::array<std::int32_t, 2>& e) {
    const Triangle &f = tris[static_cast<std::size_t>(e[0])], &g = tris[static_cast<std::size_t>(e[1])];
    return dot(unit_normal(x[f[0]], x[f[1]], x[f[2]]), unit_normal(x[g[0]], x[g[1]], x[g[2]]));
  };
  std::int64_t reverted = 0;
  for (bool again = true; again;) {
    again = false;
    for (const auto& e : edges) {
      const Triangle &f = tris[static_cast<std::size_t>(e[0])], &g = tris[static_cast<std::size_t>(e[1])];
      bool moved = false;
      for (const Triangle* t : {&f, &g})
        for (std::int32_t v : *t) moved = moved || after[v] != before[v];
      if (!moved) continue;
      const double now = fold_cos(after, e);
      if (now >= bound_cos || now >= fold_cos(before, e)) continue;
      for (const Triangle* t : {&f, &g})
        for (std::int32_t v : *t)
          if (after[v] != before[v]) after[v] = before[v], ++reverted, again = true;
    }
  }
  return reverted;
}

}  // namespace

SnapResult snap_to_parts(const SurfaceMesh& surface, const std::vector<PartialMesh>& parts, const SnapOptions& o) {
  if (!(o.reach_mm > 0.0) || !(o.max_step_mm > 0.0) || !(o.min_normal_cos >= -1.0 && o.min_normal_cos <= 1.0) ||
      !(o.relax >= 0.0 && o.relax <= 1.0) || !(o.min_angle_deg >= 0.0 && o.min_angle_deg < 60.0) ||
      !(o.max_fold_deg > 0.0 && o.max_fold_deg <= 180.0) || o.iterations < 0 || o.threads < 0)
    throw InvalidInput("snap_to_parts: options out of range (reach_mm " + std::to_string(o.reach_mm) +
                       ", max_step_mm " + std::to_string(o.max_step_mm) + ", min_normal_cos " +
                       std::to_string(o.min_normal_cos) + ", relax " + std::to_string(o.relax) + ", min_angle_deg " +
                       std::to_string(o.min_angle_deg) + ", iterations " + std::to_string(o.iterations) + ")");
  const std::size_t nv = surface.vertices_lps_mm.size();
  if (nv == 0 || surface.triangles.empty()) throw InvalidInput("snap_to_parts: the surface is empty");
  for (const Triangle& t : surface.triangles)
    for (std::int32_t v : t)
      if (v < 0 || static_cast<std::size_t>(v) >= nv)
        throw InvalidInput("snap_to_parts: triangle index " + std::to_string(v) + " out of range");

  Target target;
  for (const PartialMesh& p : parts) {
    const auto n = p.vertices_lps_mm.size();
    if (p.is_static.size() != n) throw InvalidInput("snap_to_parts: a partial mesh's static flags do not match");
    for (const Triangle& t : p.triangles) {
      bool ok = true;
      for (std::int32_t v : t) ok = ok && v >= 0 && static_cast<std::size_t>(v) < n && !p.is_static[v];
      if (!ok) continue;
      const Vec3 &a = p.vertices_lps_mm[t[0]], &b = p.vertices_lps_mm[t[1]], &c = p.vertices_lps_mm[t[2]];
      const Vec3 nrm = cross(b - a, c - a);
      const double len = norm(nrm);
      if (!(len > 0.0)) continue;
      target.faces.emplace_back(K::Point_3(a[0], a[1], a[2]), K::Point_3(b[0], b[1], b[2]),
                                K::Point_3(c[0], c[1], c[2]));
      target.normals.push_back((1.0 / len) * nrm);
    }
  }
  if (target.faces.empty()) throw InvalidInput("snap_to_parts: the partial meshes have no free face");
  target.tree.insert(target.faces.begin(), target.faces.end());
  target.tree.build();
  target.tree.accelerate_distance_queries();

  std::vector<std::vector<std::int32_t>> neighbours(nv);
  for (const Triangle& t : surface.triangles)
    for (int k = 0; k < 3; ++k) {
      neighbours[static_cast<std::size_t>(t[k])].push_back(t[(k + 1) % 3]);
      neighbours[static_cast<std::size_t>(t[k])].push_back(t[(k + 2) % 3]);
    }
  for (auto& n : neighbours) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }

  // Pull target of position p with vertex normal n: the closest free point; none when out of reach or facing
  // another way.
  auto pull = [&](const Vec3& p, const Vec3& n) -> std::optional<Vec3> {
    const auto [q, id] = target.tree.closest_point_and_primitive(K::Point_3(p[0], p[1], p[2]));
    const Vec3 qv{q.x(), q.y(), q.z()};
    const auto face = static_cast<std::size_t>(id - target.faces.begin());
    if (norm(qv - p) > o.reach_mm || dot(target.normals[face], n) < o.min_normal_cos) return std::nullopt;
    return qv;
  };

  SnapResult r;
  r.positions = surface.vertices_lps_mm;
  // The normal rule uses the input surface's normals: with the current ones, the vertices at the mouth of a narrow
  // fold of a partial mesh turn as their neighbours descend, and the surface zips itself down into the fold (two sheets
  // a fraction of a voxel apart, which TetGen can only fill with slivers).
  const std::vector<Vec3> input_normals = area_weighted_normals(surface.vertices_lps_mm, surface.triangles);
  const std::vector<std::array<std::int32_t, 2>> edges = edge_face_pairs(surface.triangles);
  GuardWorkspace workspace;
  for (int it = 0; it < o.iterations; ++it) {
    const std::vector<Vec3>& before = r.positions;
    const std::vector<Vec3> normals = area_weighted_normals(before, surface.triangles);
    std::vector<Vec3> after(nv);
    for_each_vertex(nv, o.threads, [&](std::size_t v) {
      Vec3 p = before[v];
      if (o.relax > 0.0 && !neighbours[v].empty()) {
        Vec3 mean{0, 0, 0};
        for (std::int32_t u : neighbours[v]) mean = mean + before[static_cast<std::size_t>(u)];
        const Vec3 d = (1.0 / static_cast<double>(neighbours[v].size())) * mean - p;
        p = p + o.relax * (d - dot(d, normals[v]) * normals[v]);
      }
      const Vec3 q = pull(p, input_normals[v]).value_or(p);
      const double len = norm(q - p);
      after[v] = len > o.max_step_mm ? p + (o.max_step_mm / len) * (q - p) : q;
    });
    double largest = 0.0;
    for (std::size_t v = 0; v < nv; ++v) largest = std::max(largest, norm(after[v] - before[v]));
    if (largest <= 1e-3) break;
    // Thin triangles, sharp folds, then intersections, until a round sets nothing back (the guard's result is clean;
    // the other set-backs can make a new intersection, so the guard always runs last).
    std::vector<std::vector<Vec3>> guarded(1);
    guarded[0] = std::move(after);
    const std::vector<GuardMesh> start{{surface.triangles, before}};
    for (;;) {
      const std::int64_t a = revert_thin_triangles(surface.triangles, before, guarded[0], o.min_angle_deg);
      const std::int64_t f =
          o.max_fold_deg < 180.0 ? revert_sharp_folds(surface.triangles, edges, before, guarded[0], o.max_fold_deg) : 0;
      const GuardResult g =
          revert_until_clean(start, guarded, {.threads = o.threads, .self = true, .between = false}, &workspace);
      r.reverted_by_angle += a;
      r.reverted_by_fold += f;
      r.reverted_by_guard += g.total_reverted;
      if (a == 0 && f == 0 && g.total_reverted == 0) break;
    }
    r.positions = std::move(guarded[0]);
    r.iterations_done = it + 1;
  }
  std::vector<std::uint8_t> on(nv, 0);
  for_each_vertex(nv, o.threads, [&](std::size_t v) {
    const std::optional<Vec3> q = pull(r.positions[v], input_normals[v]);
    on[v] = q && norm(*q - r.positions[v]) <= 1e-3;
  });
  for (std::size_t v = 0; v < nv; ++v) {
    r.snapped_vertices += on[v];
    r.max_move_mm = std::max(r.max_move_mm, norm(r.positions[v] - surface.vertices_lps_mm[v]));
  }
  return r;
}

}  // namespace psm
