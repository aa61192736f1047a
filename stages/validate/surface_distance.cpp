// Distances between triangle surfaces; see surface_distance.h.
#include "stages/validate/surface_distance.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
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

namespace {

//! surface_distance with or without the mean and rms (max_only: only the largest distance, the same value).
//! Exact pruning of the samples that serve only the max: the distance to `to` is 1-Lipschitz, so no point of a face
//! is farther than d(corner) + (the longer edge at that corner); a face whose bound is below the largest distance
//! already found cannot hold the max, and its max-only samples are skipped.
SurfaceDistance distance_impl(const SurfaceMesh& from, const std::vector<SurfaceMesh>& to, double sample_spacing_mm,
                              bool max_only) {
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
  std::vector<double> vertex_mm(from.vertices_lps_mm.size(), 0.0);

  const auto& V = from.vertices_lps_mm;
  // Runs `nblocks` blocks of work on all cores; block b's partial sums go to blocks[b].
  auto in_blocks = [&](std::size_t nblocks, std::vector<Block>& blocks, const auto& work) {
    blocks.assign(nblocks, Block{});
    std::atomic<std::size_t> next{0};
    std::atomic<bool> stop{false};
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
        work(b, blk, query);
      }
    });
  };
  auto steps_of = [&](const std::array<std::int32_t, 3>& t) {
    const double longest = std::max({norm(V[t[1]] - V[t[0]]), norm(V[t[2]] - V[t[0]]), norm(V[t[2]] - V[t[1]])});
    return std::max(1, static_cast<int>(std::ceil(longest / sample_spacing_mm)));
  };

  // Pass 1: the vertices, and (with the mean) every face's sub-triangle centroids.
  const std::size_t vertex_blocks = (verts.size() + kBlockFaces - 1) / kBlockFaces;
  const std::size_t face_blocks = max_only ? 0 : (faces.size() + kBlockFaces - 1) / kBlockFaces;
  std::vector<Block> first;
  in_blocks(vertex_blocks + face_blocks, first, [&](std::size_t b, Block& blk, const auto& query) {
    if (b < vertex_blocks) {
      const std::size_t begin = b * kBlockFaces, end = std::min(verts.size(), begin + kBlockFaces);
      for (std::size_t i = begin; i < end; ++i) vertex_mm[verts[i]] = query(V[verts[i]]);
      return;
    }
    const std::size_t fb = b - vertex_blocks, end = std::min(faces.size(), (fb + 1) * kBlockFaces);
    for (std::size_t i = fb * kBlockFaces; i < end; ++i) {
      const auto& t = from.triangles[faces[i]];
      const Vec3 a = V[t[0]], e1 = V[t[1]] - V[t[0]], e2 = V[t[2]] - V[t[0]];
      const int n = steps_of(t);
      const double w = 0.5 * norm(cross(e1, e2)) / (static_cast<double>(n) * n);
      auto at = [&](double x, double y) { return a + (x / n) * e1 + (y / n) * e2; };
      auto add = [&](double d) {
        blk.weighted_sum += w * d;
        blk.weighted_sq += w * d * d;
        blk.weight += w;
      };
      for (int x = 0; x < n; ++x)
        for (int y = 0; x + y < n; ++y) {
          add(query(at(x + 1.0 / 3.0, y + 1.0 / 3.0)));
          if (x + y + 1 < n) add(query(at(x + 2.0 / 3.0, y + 2.0 / 3.0)));
        }
    }
  });
  double best = -1.0;
  for (const Block& blk : first) best = std::max(best, blk.max_mm);

  // Pass 2: the max-only samples (grid nodes other than the corners; with max_only the centroids too) of the faces
  // whose bound reaches the largest distance of pass 1.
  std::vector<std::int32_t> candidates;
  for (std::int32_t f : faces) {
    const auto& t = from.triangles[f];
    double bound = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k) {
      const Vec3& c = V[t[k]];
      bound = std::min(bound, vertex_mm[t[k]] + std::max(norm(V[t[(k + 1) % 3]] - c), norm(V[t[(k + 2) % 3]] - c)));
    }
    if (bound >= best) candidates.push_back(f);
  }
  std::vector<Block> second;
  in_blocks((candidates.size() + kBlockFaces - 1) / kBlockFaces, second,
            [&](std::size_t b, Block&, const auto& query) {
              const std::size_t end = std::min(candidates.size(), (b + 1) * kBlockFaces);
              for (std::size_t i = b * kBlockFaces; i < end; ++i) {
                const auto& t = from.triangles[candidates[i]];
                const Vec3 a = V[t[0]], e1 = V[t[1]] - V[t[0]], e2 = V[t[2]] - V[t[0]];
                const int n = steps_of(t);
                auto at = [&](double x, double y) { return a + (x / n) * e1 + (y / n) * e2; };
                for (int x = 0; x <= n; ++x)
                  for (int y = 0; x + y <= n; ++y)
                    if (!((x == 0 && y == 0) || x == n || y == n)) query(at(x, y));
                if (max_only)
                  for (int x = 0; x < n; ++x)
                    for (int y = 0; x + y < n; ++y) {
                      query(at(x + 1.0 / 3.0, y + 1.0 / 3.0));
                      if (x + y + 1 < n) query(at(x + 2.0 / 3.0, y + 2.0 / 3.0));
                    }
              }
            });

  SurfaceDistance out;
  double sum = 0.0, sq = 0.0, weight = 0.0;
  out.max_mm = -1.0;
  for (const std::vector<Block>* pass : {&first, &second})
    for (const Block& blk : *pass) {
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

}  // namespace

SurfaceDistance surface_distance(const SurfaceMesh& from, const std::vector<SurfaceMesh>& to,
                                 double sample_spacing_mm) {
  return distance_impl(from, to, sample_spacing_mm, false);
}

SurfaceDistance surface_distance_max(const SurfaceMesh& from, const std::vector<SurfaceMesh>& to,
                                     double sample_spacing_mm) {
  return distance_impl(from, to, sample_spacing_mm, true);
}

double hausdorff_mm(const SurfaceMesh& a, const std::vector<SurfaceMesh>& b, double sample_spacing_mm) {
  double h = surface_distance_max(a, b, sample_spacing_mm).max_mm;
  const std::vector<SurfaceMesh> only_a{a};
  for (const SurfaceMesh& m : b) {
    bool any = false;
    for (const auto& t : m.triangles) any = any || usable(m, t);
    if (any) h = std::max(h, surface_distance_max(m, only_a, sample_spacing_mm).max_mm);
  }
  return h;
}

}  // namespace psm
