// Distances between triangle surfaces; see surface_distance.h.
#include "stages/validate/surface_distance.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <string>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"

namespace psm {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Triangle = K::Triangle_3;
using Primitive = CGAL::AABB_triangle_primitive<K, std::vector<Triangle>::const_iterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;

bool usable(const SurfaceMesh& m, const std::array<std::int32_t, 3>& t) {
  const auto nv = static_cast<std::int32_t>(m.vertices_lps_mm.size());
  for (int k = 0; k < 3; ++k)
    if (t[k] < 0 || t[k] >= nv || !all_finite(m.vertices_lps_mm[t[k]])) return false;
  return true;
}

//! Partial sums of one block of faces; blocks are fixed-size so the totals do not depend on the thread count.
struct Block {
  double max_mm = -1.0, weighted_sum = 0.0, weighted_sq = 0.0, weight = 0.0;
  Vec3 worst{0, 0, 0}, closest{0, 0, 0};
  std::int64_t samples = 0;
};

constexpr std::size_t kBlockFaces = 2048;

}  // namespace

SurfaceDistance surface_distance(const SurfaceMesh& from, const std::vector<SurfaceMesh>& to,
                                 double sample_spacing_mm) {
  if (!(std::isfinite(sample_spacing_mm) && sample_spacing_mm > 0.0))
    throw InvalidInput("surface_distance: sample_spacing_mm must be finite and > 0, got " +
                       std::to_string(sample_spacing_mm));
  std::vector<Triangle> tris;
  for (const SurfaceMesh& m : to)
    for (const auto& t : m.triangles) {
      if (!usable(m, t)) continue;
      const auto& V = m.vertices_lps_mm;
      const K::Point_3 a(V[t[0]][0], V[t[0]][1], V[t[0]][2]), b(V[t[1]][0], V[t[1]][1], V[t[1]][2]),
          c(V[t[2]][0], V[t[2]][1], V[t[2]][2]);
      if (!CGAL::collinear(a, b, c)) tris.emplace_back(a, b, c);
    }
  if (tris.empty()) throw InvalidInput("surface_distance: the target surfaces have no usable triangle");
  std::vector<std::int32_t> faces;
  for (std::size_t f = 0; f < from.triangles.size(); ++f)
    if (usable(from, from.triangles[f])) faces.push_back(static_cast<std::int32_t>(f));
  if (faces.empty()) throw InvalidInput("surface_distance: surface '" + from.organ + "' has no usable triangle");

  Tree tree(tris.begin(), tris.end());
  tree.build();
  tree.accelerate_distance_queries();  // built here, so the concurrent queries below only read

  // Sample vertices once (every vertex of a usable face), then per face the grid nodes other than its corners.
  std::vector<bool> used(from.vertices_lps_mm.size(), false);
  for (std::int32_t f : faces)
    for (std::int32_t v : from.triangles[f]) used[v] = true;
  std::vector<std::int32_t> verts;
  for (std::size_t v = 0; v < used.size(); ++v)
    if (used[v]) verts.push_back(static_cast<std::int32_t>(v));

  const std::size_t face_blocks = (faces.size() + kBlockFaces - 1) / kBlockFaces;
  const std::size_t nblocks = face_blocks + (verts.size() + kBlockFaces - 1) / kBlockFaces;
  std::vector<Block> blocks(nblocks);
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  const auto& V = from.vertices_lps_mm;
  run_workers(resolve_threads(0, static_cast<std::int64_t>(nblocks)), stop, [&](int) {
    for (std::size_t b = next++; b < nblocks && !stop; b = next++) {
      Block& blk = blocks[b];
      // Each query starts from the previous answer (nearby samples run in sequence): only a tighter initial bound,
      // the result is still the exact closest point.
      Tree::Point_and_primitive_id hint;
      bool have_hint = false;
      auto query = [&](const Vec3& p) {
        const K::Point_3 q(p[0], p[1], p[2]);
        hint = have_hint ? tree.closest_point_and_primitive(q, hint) : tree.closest_point_and_primitive(q);
        have_hint = true;
        const K::Point_3& c = hint.first;
        const double d = std::sqrt(CGAL::squared_distance(q, c));
        ++blk.samples;
        if (d > blk.max_mm) {
          blk.max_mm = d;
          blk.worst = p;
          blk.closest = {c.x(), c.y(), c.z()};
        }
        return d;
      };
      if (b >= face_blocks) {
        const std::size_t first = (b - face_blocks) * kBlockFaces, end = std::min(verts.size(), first + kBlockFaces);
        for (std::size_t i = first; i < end; ++i) query(V[verts[i]]);
        continue;
      }
      const std::size_t end = std::min(faces.size(), (b + 1) * kBlockFaces);
      for (std::size_t i = b * kBlockFaces; i < end; ++i) {
        const auto& t = from.triangles[faces[i]];
        const Vec3 a = V[t[0]], e1 = V[t[1]] - V[t[0]], e2 = V[t[2]] - V[t[0]];
        const double longest = std::max({norm(e1), norm(e2), norm(V[t[2]] - V[t[1]])});
        const int n = std::max(1, static_cast<int>(std::ceil(longest / sample_spacing_mm)));
        const double area = 0.5 * norm(cross(e1, e2));
        auto at = [&](double x, double y) { return a + (x / n) * e1 + (y / n) * e2; };
        for (int x = 0; x <= n; ++x)  // grid nodes on edges and inside (not the corners): the max only
          for (int y = 0; x + y <= n; ++y)
            if (!((x == 0 && y == 0) || x == n || y == n)) query(at(x, y));
        const double w = area / (static_cast<double>(n) * n);
        for (int x = 0; x < n; ++x)
          for (int y = 0; x + y < n; ++y) {
            auto add = [&](double d) {
              blk.weighted_sum += w * d;
              blk.weighted_sq += w * d * d;
              blk.weight += w;
            };
            add(query(at(x + 1.0 / 3.0, y + 1.0 / 3.0)));
            if (x + y + 1 < n) add(query(at(x + 2.0 / 3.0, y + 2.0 / 3.0)));
          }
      }
    }
  });

  SurfaceDistance out;
  double sum = 0.0, sq = 0.0, weight = 0.0;
  out.max_mm = -1.0;
  for (const Block& blk : blocks) {
    if (blk.max_mm > out.max_mm) {
      out.max_mm = blk.max_mm;
      out.worst_lps_mm = blk.worst;
      out.closest_lps_mm = blk.closest;
    }
    sum += blk.weighted_sum;
    sq += blk.weighted_sq;
    weight += blk.weight;
    out.samples += blk.samples;
  }
  out.max_mm = std::max(out.max_mm, 0.0);
  if (weight > 0.0) {
    out.mean_mm = sum / weight;
    out.rms_mm = std::sqrt(sq / weight);
  }
  return out;
}

double hausdorff_mm(const SurfaceMesh& a, const std::vector<SurfaceMesh>& b, double sample_spacing_mm) {
  double h = surface_distance(a, b, sample_spacing_mm).max_mm;
  const std::vector<SurfaceMesh> only_a{a};
  for (const SurfaceMesh& m : b) {
    bool any = false;
    for (const auto& t : m.triangles) any = any || usable(m, t);
    if (any) h = std::max(h, surface_distance(m, only_a, sample_spacing_mm).max_mm);
  }
  return h;
}

}  // namespace psm
